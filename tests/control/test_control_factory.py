"""make_path / make_controller, the pure-pursuit baseline, and closed loops on shipped paths."""

from pathlib import Path as FsPath

import numpy as np
import pytest

from control.factory import make_controller, make_path
from control.frenet import FrenetController
from control.maps import MapError, point_segment_distance, signed_polygon_distance
from control.params import ControllerParams, PathParams
from control.pure_pursuit import PurePursuitController, pure_pursuit_omega
from graphnav import config
from graphnav.config.packaged import CONFIG_DIR
from graphnav.config.sim import RobotParams
from graphnav.sim.unicycle import integrate_arc

REPO = FsPath(__file__).resolve().parents[2]
ROBOT = RobotParams()


def drive(controller, pose=(0.0, 0.0, 0.0), rate_hz=30.0, t_max_s=600.0):
    """The exact unicycle (graphnav.sim.unicycle) under zero-order-held commands at the control
    rate; returns the poses and the time [s] at the end."""
    x, y, th = pose
    dt = 1.0 / rate_hz
    t = 0.0
    traj = [(x, y, th)]
    while t < t_max_s and not controller.done:
        cmd = controller.step(t, x, y, th)
        assert abs(cmd.omega_radps) <= ROBOT.omega_max_radps + 1e-12
        x, y, th = integrate_arc(x, y, th, cmd.v_mps, cmd.omega_radps, dt)
        t += dt
        traj.append((x, y, th))
    return np.array(traj), t


def test_make_path_kinds(tmp_path):
    path, ctx = make_path(PathParams())
    assert path.closed and path.laps == 3 and ctx.map is None
    assert path.total_length_m == pytest.approx(3 * path.length_m)
    assert 17.0 < path.total_length_m < 19.0  # the paper's ~18 m
    wp, _ = make_path(PathParams(kind="waypoints", waypoints=((0, 0), (1, 0), (2, 1))))
    assert not wp.closed
    mp, ctx = make_path(PathParams(kind="map", map_file="maps/deployment_rooms.toml"), CONFIG_DIR)
    assert ctx.map is not None and not mp.closed
    with pytest.raises(config.ConfigError, match=r"path\.map_file: required"):
        config.from_dict({"path": {"kind": "map"}})
    with pytest.raises(config.ConfigError, match=r"path\.waypoints: kind = 'waypoints' needs"):
        config.from_dict({"path": {"kind": "waypoints", "waypoints": [[0.0, 0.0]]}})
    with pytest.raises(MapError, match="no such map file"):
        make_path(PathParams(kind="map", map_file="nope.toml"), tmp_path)


def test_make_controller_selects_by_kind():
    path, _ = make_path(PathParams())
    assert isinstance(make_controller(path, ControllerParams(), 1.5), FrenetController)
    pp = make_controller(path, ControllerParams(kind="pure_pursuit"), 1.5)
    assert isinstance(pp, PurePursuitController)
    cfg = config.from_dict({"controller": {"kind": "pure_pursuit", "lookahead_m": 0.3}})
    assert isinstance(make_controller(path, cfg.controller, 1.5), PurePursuitController)


def test_pure_pursuit_arc_through_the_goal():
    # goal at (1, 1) from the origin heading +x: arc of radius 1, CCW
    assert pure_pursuit_omega(0.0, 0.0, 0.0, np.array([1.0, 1.0]), 0.2) == pytest.approx(0.2)
    assert pure_pursuit_omega(0.0, 0.0, 0.0, np.array([1.0, -1.0]), 0.2) == pytest.approx(-0.2)


def map_clearance_of(traj_xy, m):
    a = np.array([w.p0 for w in m.walls])
    b = np.array([w.p1 for w in m.walls])
    d = point_segment_distance(traj_xy, a, b).min()
    for r in m.regions:
        d = min(d, signed_polygon_distance(traj_xy, r.polygon_xy_m).min())
    return d


@pytest.mark.parametrize("kind", ["frenet", "pure_pursuit"])
def test_both_controllers_drive_the_deployment_path_and_stop_at_the_start(kind):
    path, ctx = make_path(PathParams(kind="map", map_file="maps/deployment_rooms.toml"), CONFIG_DIR)
    c = make_controller(path, ControllerParams(kind=kind), ROBOT.omega_max_radps)
    traj, t = drive(c)
    assert c.done
    assert np.hypot(*traj[-1, :2]) < 0.06  # at rest at the start position
    xy = traj[::3, :2]
    dev = np.linalg.norm(path.position(path.project(xy)) - xy, axis=1)
    clearance = map_clearance_of(traj[:, :2], ctx.map)
    print(
        f"\n{kind}: deployment path {path.length_m:.2f} m in {t:.1f} s, max deviation "
        f"{dev.max() * 1000:.1f} mm, min clearance of the robot centre {clearance:.3f} m"
    )
    assert clearance > ROBOT.radius_m  # the robot disc touched nothing
    assert dev.max() < (0.01 if kind == "frenet" else 0.08)


@pytest.mark.parametrize("kind", ["frenet", "pure_pursuit"])
def test_both_controllers_do_three_lissajous_circuits_from_the_paper_start(kind):
    path, _ = make_path(PathParams())
    c = make_controller(path, ControllerParams(kind=kind), ROBOT.omega_max_radps)
    traj, t = drive(c)
    assert c.done
    assert c.s_m - path.project(np.zeros(2)) == pytest.approx(path.total_length_m, abs=0.05)
    # after the first circuit the robot is on the path
    k = int(len(traj) * 0.4)
    xy = traj[k::3, :2]
    dev = np.linalg.norm(path.position(path.project(xy)) - xy, axis=1)
    print(
        f"\n{kind}: Lissajous x3 in {t:.1f} s, max deviation after 40 % {dev.max() * 1000:.1f} mm"
    )
    assert dev.max() < (0.005 if kind == "frenet" else 0.06)

"""Map files: loader errors name file and key; the deployment map (Fig. 12) clears everything."""

import math

import numpy as np
import pytest

from control.maps import (
    MapError,
    check_clearance,
    load_map,
    parse_map,
    point_segment_distance,
    signed_polygon_distance,
)
from graphnav.config.packaged import CONFIG_DIR
from graphnav.config.sim import RobotParams

MAPS = CONFIG_DIR / "maps"
DEPLOY = MAPS / "deployment_rooms.toml"
RADIUS = RobotParams().radius_m  # 0.26 m


def test_deployment_path_clears_walls_and_regions_by_the_robot_radius():
    m = load_map(DEPLOY)
    path = m.build_path()
    report = check_clearance(path, m, RADIUS)
    print("\n" + str(report))
    assert report.ok, str(report)
    assert report.min_clearance_m > 0.1
    # walls and regions are really there (the check is not vacuous)
    assert len(m.walls) >= 9 and len(m.regions) >= 5


def test_deployment_path_starts_at_the_start_pose_and_returns():
    m = load_map(DEPLOY)
    path = m.build_path()
    g0 = path.evaluate(0.0)
    assert (float(g0.x_m), float(g0.y_m), float(g0.theta_rad)) == pytest.approx((0, 0, 0), abs=1e-9)
    np.testing.assert_allclose(path.position(path.length_m), [0.0, 0.0], atol=1e-9)


def test_deployment_map_has_three_850mm_doors_crossed_by_the_path():
    m = load_map(DEPLOY)
    ends = np.array([p for w in m.walls for p in (w.p0, w.p1)])
    path = m.build_path()
    xy = path.position(np.linspace(0.0, path.length_m, 6000))
    doors = [p for p in m.points_of_interest if p.name.startswith("door")]
    assert len(doors) == 3
    for door in doors:
        c = np.array(door.xy_m)
        jambs = ends[np.argsort(np.linalg.norm(ends - c, axis=1))[:2]]
        assert np.linalg.norm(jambs[0] - jambs[1]) == pytest.approx(0.85, abs=1e-9)
        assert np.min(np.linalg.norm(xy - c, axis=1)) < 0.01  # path through the door centre


def test_a_path_moved_into_a_wall_is_reported_with_the_segment():
    m = load_map(DEPLOY)
    wp = m.waypoints_xy_m.copy()
    near_door_a = np.linalg.norm(wp - [-2.0, 2.0], axis=1) < 0.9
    wp[near_door_a, 1] += 0.3  # shift the door crossing 0.3 m north: into the wall
    report = check_clearance(m.build_path(wp), m, RADIUS)
    assert not report.ok
    names = [v.obstacle for v in report.violations]
    assert any("dividing wall north of door A" in n and "segment 0" in n for n in names), names
    v = next(v for v in report.violations if "north of door A" in v.obstacle)
    assert v.kind == "wall" and v.s_from_m <= v.s_worst_m <= v.s_to_m
    assert v.clearance_m < 0.0
    assert "TOO CLOSE" in str(report) and "north of door A" in str(report)


def test_a_path_through_a_forbidden_region_is_reported():
    table = {
        "walls": [],
        "forbidden_regions": [{"name": "box", "polygon": [[1, -1], [2, -1], [2, 1], [1, 1]]}],
        "path": {"waypoints": [[0, 0], [3, 0]]},
    }
    report = check_clearance(parse_map(table).build_path(), parse_map(table), RADIUS)
    (v,) = report.violations
    assert v.kind == "region" and "box" in v.obstacle
    assert v.s_from_m == pytest.approx(1.0 - RADIUS, abs=0.01)
    assert v.s_to_m == pytest.approx(2.0 + RADIUS, abs=0.01)
    assert v.clearance_m == pytest.approx(-0.5 - RADIUS, abs=1e-3)  # 0.5 m deep inside


def test_distance_primitives():
    xy = np.array([[0.0, 1.0], [2.0, 0.0], [-1.0, -1.0]])
    d = point_segment_distance(xy, np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]))[:, 0]
    np.testing.assert_allclose(d, [1.0, 1.0, math.sqrt(2.0)])
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    sd = signed_polygon_distance(np.array([[0.5, 0.5], [0.5, 1.5], [0.9, 0.5]]), sq)
    np.testing.assert_allclose(sd, [-0.5, 0.5, -0.1])


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (
            "[[walls]]\nname='w'\npoints=[[0,0],[1]]\n[path]\nwaypoints=[[0,0],[1,0]]",
            "walls[0].points[1]: expected [x, y]",
        ),
        (
            "[[forbidden_regions]]\npolygon=[[0,0],[1,0]]\n[path]\nwaypoints=[[0,0],[1,0]]",
            "forbidden_regions[0].polygon: expected a list of at least 3",
        ),
        ("[[walls]]\npoints=[[0,0],[1,0]]", "path: missing"),
        ("[path]\nwaypoints=[[0,0],[0,0]]", "path.waypoints[0] and waypoints[1]"),
        ("[path]\nwaypoints=[[0,0],[1,0]]\nclosed='yes'", "path.closed: expected true or false"),
        ("[path]\nwaypoints=[[0,0],[1,0]]\nspeed=1", "path.speed: unknown key"),
        (
            "[[points_of_interest]]\nname='p'\n[path]\nwaypoints=[[0,0],[1,0]]",
            "points_of_interest[0].xy_m: missing",
        ),
        ("[path\n", "not valid TOML"),
    ],
)
def test_bad_map_files_name_file_and_key(tmp_path, text, needle):
    f = tmp_path / "bad_map.toml"
    f.write_text(text)
    with pytest.raises(MapError) as info:
        load_map(f)
    msg = str(info.value)
    assert msg.startswith(str(f)) and needle in msg, msg


def test_missing_map_file():
    with pytest.raises(MapError, match="no such map file"):
        load_map(MAPS / "nope.toml")

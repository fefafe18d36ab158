"""``graphnav import``: a bag, or a folder of CSV / TUM files -> a run log (atomic), and
beside it the config overlay of the messages' rates and noise figures
(:mod:`graphnav.io.import_overlay`)."""

from __future__ import annotations

from pathlib import Path

from graphnav.io.import_overlay import IMPORT_OVERLAY, overlay_text
from graphnav.io.streams import convert, discard, finish_output, prepare_temp_dir, write_runlog
from graphnav.io.topic_map import TopicMap, load_map

__all__ = ["BAG_SUFFIXES", "import_log", "is_bag", "list_source"]

BAG_SUFFIXES = (".bag", ".mcap", ".db3")


def is_bag(source: Path) -> bool:
    """A ROS 1 bag, a ROS 2 storage file, or a rosbag2 folder (metadata.yaml)."""
    return source.suffix in BAG_SUFFIXES or (source / "metadata.yaml").is_file()


def import_log(source: str | Path, out: str | Path, map_path: str | Path | None = None) -> dict:
    """Import ``source`` into the run log ``out``; returns the import record (meta.json's
    ``extra.import``). Nothing is left at ``out`` when it fails."""
    from graphnav.logs.images import ImageWriter

    source, out = Path(source), Path(out)
    tmap = load_map(map_path)
    tmp = prepare_temp_dir(out)
    try:
        images = ImageWriter(tmp, "png")
        if is_bag(source):
            from graphnav.io.bag_import import read_bag

            raw = read_bag(source, tmap, images)
        else:
            from graphnav.io.tabular import read_tabular

            raw = read_tabular(source, tmap)
        images_meta = images.close()
        if images_meta["count"] == 0:
            images.path.unlink()
            images_meta = None
        samples, cfg, record = convert(raw, tmap)
        record["overlay"] = IMPORT_OVERLAY
        write_runlog(tmp, samples, cfg, record, images_meta)
        (tmp / IMPORT_OVERLAY).write_text(overlay_text(samples, record), encoding="utf-8")
        finish_output(tmp, out)
    except BaseException:
        discard(tmp)
        raise
    return record


def list_source(source: str | Path, map_path: str | Path | None = None) -> list[dict]:
    """``--list``: per topic (bags) its type, count, mean rate and role."""
    from graphnav.io.bag_import import list_topics

    source = Path(source)
    tmap: TopicMap = load_map(map_path)
    return list_topics(source, tmap)

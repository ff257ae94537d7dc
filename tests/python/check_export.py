"""Checks `cogmap export` output with independent readers.

Usage: check_export.py MAP_JSON NAME [POINTS_JSON]

Reads NAME.yaml with PyYAML and NAME.pgm with Pillow (ROS map_server
format) and NAME.geojson with `json`, and checks them against the
partitions of MAP_JSON (the map the export was made from):

- the YAML has the map_server keys (image, resolution, origin [x, y, yaw],
  negate 0, occupied_thresh 0.65, free_thresh 0.196) and names the PGM;
- every pixel is 0 (occupied), 254 (free) or 205 (unknown), and is the
  label of the partition holding its centre (the top row is the largest
  y; the origin is the lower-left pixel's corner): the occupied pixels
  are exactly the pixel centres inside occupied partitions;
- POINTS_JSON (optional): [[x, y, value], ...] pixels at known places;
- the GeoJSON is a FeatureCollection whose Polygons are closed,
  counter-clockwise rings of the partitions (same ids, labels, visits),
  whose Points are free partitions, and whose LineStrings join two nodes.

Prints one line per check group and exits non-zero on the first failure.
"""

import json
import sys

import yaml
from PIL import Image

OCCUPIED, FREE, UNKNOWN = 0, 254, 205


def label_at(partitions, universe, x, y):
    """The value the pixel centred at (x, y) must have (free wins on a shared edge)."""
    x0, y0, x1, y1 = universe
    if x > x1 or y > y1:
        return UNKNOWN
    best = None
    for p in partitions:
        px0, py0, px1, py1 = p["rect"]
        if px0 <= x <= px1 and py0 <= y <= py1:
            if best is None or (best == "occupied" and p["label"] == "free"):
                best = p["label"]
    return {"free": FREE, "occupied": OCCUPIED, None: UNKNOWN}[best]


def check_ros(state, name, points):
    with open(name + ".yaml", encoding="utf-8") as f:
        meta = yaml.safe_load(f)
    for key in ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh"):
        assert key in meta, f"{name}.yaml: no {key!r}: {meta}"
    assert meta["negate"] == 0, meta
    assert meta["occupied_thresh"] == 0.65, meta
    assert meta["free_thresh"] == 0.196, meta
    assert len(meta["origin"]) == 3 and meta["origin"][2] == 0.0, meta
    assert meta["image"] == name.split("/")[-1] + ".pgm", meta
    image = Image.open(name + ".pgm")
    image.load()
    assert image.format == "PPM" and image.mode == "L", (image.format, image.mode)
    width, height = image.size
    res = float(meta["resolution"])
    ox, oy = meta["origin"][0], meta["origin"][1]
    universe = state["universe"]
    assert abs(ox - universe[0]) < 1e-9 and abs(oy - universe[1]) < 1e-9, (meta, universe)
    assert width * res >= universe[2] - universe[0] - 1e-9, (width, res, universe)
    assert height * res >= universe[3] - universe[1] - 1e-9, (height, res, universe)
    pixels = image.load()
    mismatches = []
    counts = {OCCUPIED: 0, FREE: 0, UNKNOWN: 0}
    for row in range(height):
        y = oy + (height - row - 0.5) * res
        for col in range(width):
            x = ox + (col + 0.5) * res
            value = pixels[col, row]
            assert value in counts, f"pixel ({col}, {row}) = {value}"
            counts[value] += 1
            expected = label_at(state["partitions"], universe, x, y)
            if value != expected:
                mismatches.append((col, row, x, y, value, expected))
    assert not mismatches, f"{len(mismatches)} pixels disagree with the partitions: {mismatches[:5]}"
    assert counts[OCCUPIED] > 0 and counts[FREE] > 0, counts
    for x, y, want in points:
        col = int((x - ox) / res)
        row = height - 1 - int((y - oy) / res)
        got = pixels[col, row]
        assert got == want, f"pixel at ({x}, {y}) = ({col}, {row}) is {got}, want {want}"
    print(
        f"ros: {width} x {height} at {res} m, {counts[OCCUPIED]} occupied, "
        f"{counts[FREE]} free, {counts[UNKNOWN]} unknown pixels, all match the partitions"
    )


def ring_area(ring):
    return sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(ring, ring[1:])) / 2.0


def check_geojson(state, name):
    with open(name + ".geojson", encoding="utf-8") as f:
        doc = json.load(f)
    assert doc["type"] == "FeatureCollection", doc.get("type")
    partitions = {p["id"]: p for p in state["partitions"]}
    polygons, nodes, edges = {}, set(), []
    for feature in doc["features"]:
        assert feature["type"] == "Feature", feature
        geometry, props = feature["geometry"], feature["properties"]
        if geometry["type"] == "Polygon":
            ring = geometry["coordinates"][0]
            assert len(geometry["coordinates"]) == 1, "no holes expected"
            assert len(ring) >= 4 and ring[0] == ring[-1], f"ring not closed: {ring}"
            assert ring_area(ring) > 0, f"ring not counter-clockwise: {ring}"
            pid = props["id"]
            assert feature["id"] == pid and pid not in polygons, f"duplicate id {pid}"
            p = partitions[pid]
            assert props["label"] == p["label"] and props["visits"] == p["visits"], (props, p)
            x0, y0, x1, y1 = p["rect"]
            assert abs(ring_area(ring) - (x1 - x0) * (y1 - y0)) < 1e-9
            polygons[pid] = props
        elif geometry["type"] == "Point":
            assert props["kind"] == "node" and len(geometry["coordinates"]) == 2
            assert partitions[props["id"]]["label"] == "free", props
            nodes.add(props["id"])
        elif geometry["type"] == "LineString":
            assert props["kind"] == "edge" and len(geometry["coordinates"]) >= 2
            edges.append((props["from"], props["to"]))
        else:
            raise AssertionError(f"unexpected geometry {geometry['type']}")
    assert set(polygons) == set(partitions), (sorted(polygons), sorted(partitions))
    for a, b in edges:
        assert a in nodes and b in nodes and a != b, (a, b, sorted(nodes))
    print(f"geojson: {len(polygons)} partitions, {len(nodes)} nodes, {len(edges)} edges, valid")


def main():
    map_json, name = sys.argv[1], sys.argv[2]
    points = []
    if len(sys.argv) > 3:
        with open(sys.argv[3], encoding="utf-8") as f:
            points = json.load(f)
    with open(map_json, encoding="utf-8") as f:
        state = json.load(f)
    check_ros(state, name, points)
    check_geojson(state, name)


if __name__ == "__main__":
    main()

"""A LeRobot v3.0 export opened with pyarrow alone, as LeRobot's loader reads it: every
parquet file and its schema, the pandas metadata of tasks.parquet, the episodes' index
ranges against the data, and the frames, states, actions and efforts equal to the npy
dataset they came from."""

import json
import struct
import zlib

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from conftest import run

VECTORS = {"observation.state": "joints", "action": "commands",
           "observation.effort": "torques", "observation.wrench": "wrench",
           "observation.tcp": "tcp",
           "observation.environment_state": "props"}


@pytest.fixture(scope="module")
def export(dpl_bin, picking_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("lerobot") / "picking"
    run(dpl_bin, "export", "--format", "lerobot", str(picking_data), str(out))
    return out


def info_of(root):
    return json.loads((root / "meta" / "info.json").read_text())


def npy_split(data, split):
    manifest = json.loads((data / split / "manifest.json").read_text())
    return manifest, {p.stem: np.load(p) for p in (data / split).glob("*.npy")}


def unpadded(array, lengths):
    """The rows of each sequence up to its true length, concatenated."""
    return np.concatenate([array[i, :n] for i, n in enumerate(lengths)])


def decode_png(data):
    """An 8-bit RGB, non-interlaced PNG to an [H, W, 3] array (zlib and the PNG filters)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, header = 8, b"", None
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    width, height, depth, color, _, _, interlace = header
    assert (depth, color, interlace) == (8, 2, 0), header
    raw = zlib.decompress(idat)
    stride, bpp = width * 3, 3
    out = np.zeros((height, stride), dtype=np.uint8)
    for y in range(height):
        kind, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        prev = out[y - 1] if y else np.zeros(stride, dtype=np.uint8)
        for x in range(stride):
            a = line[x - bpp] if x >= bpp else 0
            b, c = int(prev[x]), int(prev[x - bpp]) if x >= bpp else 0
            if kind == 1:
                line[x] = (line[x] + a) & 255
            elif kind == 2:
                line[x] = (line[x] + b) & 255
            elif kind == 3:
                line[x] = (line[x] + (a + b) // 2) & 255
            elif kind == 4:
                p = a + b - c
                pa_, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa_ <= pb and pa_ <= pc else (b if pb <= pc else c)
                line[x] = (line[x] + pred) & 255
        out[y] = np.frombuffer(bytes(line), dtype=np.uint8)
    return out.reshape(height, width, 3)


def test_every_parquet_file_has_the_layouts_schema(export):
    files = sorted(export.rglob("*.parquet"))
    names = {str(f.relative_to(export)) for f in files}
    for root in ("", "sensor_50hz/"):
        for f in ("meta/tasks.parquet", "meta/episodes/chunk-000/file-000.parquet",
                  "data/chunk-000/file-000.parquet"):
            assert root + f in names
    for f in files:
        pq.read_table(f)
    for root in (export, export / "sensor_50hz"):
        info = info_of(root)
        assert info["codebase_version"] == "v3.0" and info["video_path"] is None
        schema = pq.read_schema(root / "data" / "chunk-000" / "file-000.parquet")
        assert set(schema.names) == set(info["features"])
        for key, feature in info["features"].items():
            t = schema.field(key).type
            if feature["dtype"] == "image":
                assert t == pa.struct([("bytes", pa.binary()), ("path", pa.string())])
            elif feature["shape"] == [1]:
                assert t == pa.from_numpy_dtype(np.dtype(feature["dtype"])), key
            else:
                assert pa.types.is_fixed_size_list(t) and t.list_size == feature["shape"][0]
                assert t.value_type == pa.float32(), key
        episodes = pq.read_schema(root / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
        for column in ("episode_index", "length", "data/chunk_index", "data/file_index",
                       "dataset_from_index", "dataset_to_index"):
            assert episodes.field(column).type == pa.int64()
        assert episodes.field("tasks").type == pa.list_(pa.string())


def test_the_task_string_is_the_pandas_index(export):
    for root in (export, export / "sensor_50hz"):
        table = pq.read_table(root / "meta" / "tasks.parquet")
        assert table.schema.pandas_metadata["index_columns"] == ["task"]
        assert table.column("task").to_pylist() == ["Pick up the cube and lift it."]
        assert table.column("task_index").to_pylist() == [0]
        assert table.schema.field("task_index").type == pa.int64()


def test_episode_ranges_agree_with_the_data_and_the_npy_lengths(export, picking_data):
    for root, key, fps in ((export, "lengths", 10), (export / "sensor_50hz", "lengths_50hz", 50)):
        info = info_of(root)
        lengths, splits, start = [], {}, 0
        for split in ("train", "validation"):
            manifest, _ = npy_split(picking_data, split)
            lengths += manifest[key]
            splits[split] = f"{start}:{start + manifest['sequences']}"
            start += manifest["sequences"]
        assert info["splits"] == splits and info["fps"] == fps
        episodes = pq.read_table(root / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
        data = pq.read_table(root / "data" / "chunk-000" / "file-000.parquet")
        assert info["total_episodes"] == episodes.num_rows == len(lengths)
        assert info["total_frames"] == data.num_rows == sum(lengths)
        assert episodes.column("length").to_pylist() == lengths
        ep = np.asarray(data.column("episode_index"))
        frame = np.asarray(data.column("frame_index"))
        assert np.array_equal(np.asarray(data.column("index")), np.arange(data.num_rows))
        for e, (lo, hi) in enumerate(zip(episodes.column("dataset_from_index").to_pylist(),
                                         episodes.column("dataset_to_index").to_pylist())):
            assert hi - lo == lengths[e]
            assert np.all(ep[lo:hi] == e) and np.array_equal(frame[lo:hi], np.arange(hi - lo))
        np.testing.assert_allclose(np.asarray(data.column("timestamp")), frame / fps, atol=1e-6)


def test_frames_and_streams_equal_the_npy_dataset(export, picking_data):
    for root, suffix in ((export, ""), (export / "sensor_50hz", "_50hz")):
        data = pq.read_table(root / "data" / "chunk-000" / "file-000.parquet")
        parts = [npy_split(picking_data, s) for s in ("train", "validation")]
        key = "lengths_50hz" if suffix else "lengths"
        for column, stem in VECTORS.items():
            expected = np.concatenate([unpadded(a[stem + suffix], m[key]) for m, a in parts])
            got = np.asarray(data.column(column).to_pylist(), dtype=np.float32)
            assert np.array_equal(got.reshape(expected.shape), expected), column
        if not suffix:
            frames = np.concatenate([unpadded(a["images"], m["lengths"]) for m, a in parts])
            images = data.column("observation.image").to_pylist()
            assert len(images) == len(frames)
            for i in range(0, len(frames), 7):
                assert images[i]["path"] is None
                assert np.array_equal(decode_png(images[i]["bytes"]), frames[i]), i


def test_stats_describe_the_data(export):
    stats = json.loads((export / "meta" / "stats.json").read_text())
    data = pq.read_table(export / "data" / "chunk-000" / "file-000.parquet")
    for column in VECTORS:
        v = np.asarray(data.column(column).to_pylist(), dtype=np.float64)
        np.testing.assert_allclose(stats[column]["min"], v.min(axis=0), rtol=1e-6)
        np.testing.assert_allclose(stats[column]["max"], v.max(axis=0), rtol=1e-6)
        np.testing.assert_allclose(stats[column]["mean"], v.mean(axis=0), rtol=1e-5, atol=1e-7)
        assert stats[column]["count"] == [len(v)]
    image = np.asarray(stats["observation.image"]["mean"])
    assert image.shape == (3, 1, 1) and np.all((0 <= image) & (image <= 1))


def test_demos_writes_the_same_bytes_as_export_and_the_check_passes(dpl_bin, export, tmp_path):
    out = tmp_path / "direct"
    run(dpl_bin, "demos", "--task", "picking", "--num", "6", "--image-size", "16",
        "--seed", "3", "--out", str(out), "--format", "lerobot")
    files = sorted(p.relative_to(export) for p in export.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    for f in files:
        assert (export / f).read_bytes() == (out / f).read_bytes(), f
    assert run(dpl_bin, "export", "--check", str(out)).strip().endswith("ok")


def test_lerobot_itself_loads_the_export(export, picking_data, monkeypatch):
    """LeRobot's own loader, where it is installed (it needs torch; CI has it not):
    frames with a chunk of future actions, as ACT and diffusion policies sample them."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    lerobot_dataset = pytest.importorskip("lerobot.datasets.lerobot_dataset")
    ds = lerobot_dataset.LeRobotDataset("local/picking", root=export,
                                        delta_timestamps={"action": [0.0, 0.1, 0.2]})
    info = info_of(export)
    assert (ds.num_episodes, ds.num_frames, ds.fps) == (info["total_episodes"],
                                                        info["total_frames"], 10)
    frame = ds[0]
    assert frame["task"] == "Pick up the cube and lift it."
    assert tuple(frame["action"].shape) == (3, 8)
    _, arrays = npy_split(picking_data, "train")
    image = (frame["observation.image"].permute(1, 2, 0).numpy() * 255).round()
    assert np.array_equal(image.astype(np.uint8), arrays["images"][0, 0])
    assert np.array_equal(frame["action"][1].numpy(), arrays["commands"][0, 1])


def test_the_check_accepts_a_dataset_lerobot_wrote(dpl_bin, tmp_path, monkeypatch):
    """A third-party dataset: LeRobot's own writer (snappy parquet, the tasks as an unnamed
    pandas index, two tasks), where LeRobot is installed."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    lerobot_dataset = pytest.importorskip("lerobot.datasets.lerobot_dataset")
    vec = {"dtype": "float32", "shape": (8,), "names": [f"j{i}" for i in range(8)]}
    features = {"observation.image": {"dtype": "image", "shape": (16, 16, 3),
                                      "names": ["height", "width", "channels"]},
                "observation.state": vec, "action": vec}
    root = tmp_path / "third"
    ds = lerobot_dataset.LeRobotDataset.create("local/third", fps=10, root=root,
                                               features=features, use_videos=False)
    rng = np.random.default_rng(0)
    for e, task in enumerate(("Open the drawer.", "Open the door.")):
        for _ in range(4 + e):
            ds.add_frame({"observation.image": rng.integers(0, 255, (16, 16, 3), dtype=np.uint8),
                          "observation.state": rng.standard_normal(8).astype(np.float32),
                          "action": rng.standard_normal(8).astype(np.float32), "task": task})
        ds.save_episode()
    if hasattr(ds, "finalize"):
        ds.finalize()
    report = json.loads(run(dpl_bin, "export", "--check", str(root), "--json"))
    assert report[0]["episodes"] == 2 and report[0]["frames"] == 9
    assert sorted(report[0]["tasks"]) == ["Open the door.", "Open the drawer."]

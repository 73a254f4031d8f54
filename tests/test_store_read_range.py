"""Store.read_range: a time range of a channel equals the same mask over a whole read, reading
only the row groups the range overlaps (the store of a long recording is read block by block)."""
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from rigpipe.ingest_api import ingest
from rigpipe.store import Store


@pytest.fixture(scope="module")
def demo_store(tmp_path_factory):
    from pathlib import Path

    rec = Path(__file__).resolve().parents[1] / "recordings" / "demo.mcap"
    return ingest(rec, out=tmp_path_factory.mktemp("rr") / "demo.rigpipe", derive=False)


def test_ranges_equal_a_mask_of_the_whole_channel(demo_store):
    for name in demo_store.channel_names:
        a = demo_store.arrays(name)
        t = a["time_ns"]
        for lo, hi in ((int(t[t.size // 3]), int(t[2 * t.size // 3])), (None, int(t[10])), (int(t[-5]), None),
                       (int(t[0]) - 10**12, int(t[0])), (int(t[-1]) + 1, None)):
            r = demo_store.read_range(name, lo, hi)
            m = np.ones(t.size, bool)
            if lo is not None:
                m &= t >= lo
            if hi is not None:
                m &= t < hi
            for c in a:
                assert np.array_equal(r[c], a[c][m]), (name, c, lo, hi)


def test_only_overlapping_row_groups_are_read(demo_store, monkeypatch):
    name = demo_store.channel_names[0]
    a = demo_store.arrays(name)
    path = demo_store.path / demo_store.manifest["channels"][name]["file"]
    tab = pq.read_table(path)
    pq.write_table(tab, path, row_group_size=max(tab.num_rows // 8, 1), write_statistics=["time_ns"])
    st = Store.open(demo_store.path)
    seen = []
    orig = pq.ParquetFile.read_row_groups

    def spy(self, groups, *args, **kw):
        seen.append(list(groups))
        return orig(self, groups, *args, **kw)

    monkeypatch.setattr(pq.ParquetFile, "read_row_groups", spy)
    t = a["time_ns"]
    lo, hi = int(t[t.size // 2]), int(t[t.size // 2 + 5])
    r = st.read_range(name, lo, hi, columns=["time_ns"])
    assert np.array_equal(r["time_ns"], t[(t >= lo) & (t < hi)])
    assert len(seen[-1]) <= 2 < pq.ParquetFile(path).metadata.num_row_groups
    assert isinstance(pa.__version__, str)

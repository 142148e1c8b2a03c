"""A data-set directory that Parquet readers take as it is, checksums of its batch files,
and the repair of a damaged or missing batch (issue 13, item 2)."""

import pandas as pd
import pyarrow.dataset as pads
import pytest

from dataset import store
from dataset.generate import GenerationError, generate, repair
from pipelines.cli import main as cli

from helpers import Fake


def run(capsys, *argv):
    rc = cli.main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def by_id(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.sort_values("sample_id").reset_index(drop=True)


def flip_bytes(path, at=0.5, n=16):
    """Invert n bytes in the middle of a file (a damaged disk block)."""
    data = bytearray(path.read_bytes())
    i = int(len(data) * at)
    data[i:i + n] = bytes(b ^ 0xFF for b in data[i:i + n])
    path.write_bytes(bytes(data))


@pytest.fixture()
def ds(tmp_path):
    d = tmp_path / "ds"
    generate(d, 10, batch_size=4, inline=True, evaluator=Fake(), seed=3)
    return d


def test_parquet_readers_of_the_directory_return_the_rows_of_load_dataset(ds):
    import dask.dataframe as dd
    ref = by_id(store.load_dataset(ds, status="all"))
    assert len(ref) == 10
    assert (ds / store.MANIFEST).exists() and not (ds / store.LEGACY_MANIFEST).exists()
    for name, frame in (("pandas", pd.read_parquet(ds)),
                        ("pyarrow.dataset", pads.dataset(ds, format="parquet").to_table()
                         .to_pandas()),
                        ("dask", dd.read_parquet(str(ds)).compute())):
        got = by_id(frame.reset_index(drop=True))[list(ref.columns)]
        pd.testing.assert_frame_equal(got, ref, check_dtype=False, obj=name)


def test_manifest_records_the_checksum_of_every_batch_file(ds):
    m = store.read_manifest(ds)
    files = store.batch_files(ds)
    assert len(m["batches"]) == len(files) == 3
    for rec in m["batches"]:
        assert rec["sha256"] == store.file_sha256(files[rec["batch"]])
        assert len(rec["sample_ids"]) == rec["n"]
    assert store.verify(ds) == []


def test_a_legacy_manifest_is_read_and_renamed_on_the_next_write(ds):
    (ds / store.MANIFEST).rename(ds / store.LEGACY_MANIFEST)
    assert store.read_manifest(ds)["n_designs"] == 10
    assert len(store.load_dataset(ds, status="all")) == 10
    generate(ds, 12, inline=True, evaluator=Fake())
    assert (ds / store.MANIFEST).exists() and not (ds / store.LEGACY_MANIFEST).exists()
    assert len(pd.read_parquet(ds)) == 12


def test_flipped_bytes_are_reported_by_status_and_refused_by_generate(ds, capsys):
    flip_bytes(store.batch_files(ds)[1])
    problems = store.verify(ds)
    assert [(p["batch"], p["problem"]) for p in problems] == [(1, "checksum")]
    rc, out, err = run(capsys, "dataset", "status", "--dir", str(ds))
    assert rc == 1
    assert "batch-00001.parquet" in out and "checksum" in out and "hst dataset repair" in out
    assert "Traceback" not in out + err
    assert "6 ok" in out or "designs: 6" in out          # the other two batches still count
    with pytest.raises(GenerationError, match="batch-00001.parquet.*repair"):
        generate(ds, 20, inline=True, evaluator=Fake())
    with pytest.raises(ValueError, match="batch-00001.parquet"):
        store.load_dataset(ds)


@pytest.mark.parametrize("damage", ["flip", "delete", "truncate"])
def test_repair_relabels_exactly_the_designs_of_the_bad_batch(ds, damage):
    before = by_id(store.load_dataset(ds, status="all"))
    path = store.batch_files(ds)[1]
    if damage == "flip":
        flip_bytes(path)
    elif damage == "delete":
        path.unlink()
    else:
        path.write_bytes(path.read_bytes()[:100])
    fake = Fake()
    fixed = repair(ds, inline=True, evaluator=fake)
    assert [p["batch"] for p in fixed] == [1]
    assert len(fake.calls) == 4                     # the four designs of batch 1, no other
    assert store.verify(ds) == []
    after = by_id(store.load_dataset(ds, status="all"))
    cols = [c for c in before.columns if c != "wall_s"]
    pd.testing.assert_frame_equal(after[cols], before[cols])
    assert not list(ds.glob("_damaged-*")) and not (ds / store.WORK_DIR).exists()
    assert repair(ds, inline=True, evaluator=fake) == [] and len(fake.calls) == 4


@pytest.mark.slow   # 17 s; repair relabelling exactly the bad batch stays in make test
def test_repair_with_the_simulator_gives_back_the_same_labels(tmp_path, capsys):
    """Labels are repeatable: a batch re-labelled by the full model equals the lost one."""
    d = tmp_path / "real"
    generate(d, 4, batch_size=2, inline=True, seed=11)
    before = by_id(store.load_dataset(d, status="all"))
    flip_bytes(store.batch_files(d)[0], at=0.3)
    rc, out, err = run(capsys, "dataset", "repair", "--dir", str(d), "--workers", "1",
                       "--no-progress", "-q")
    assert rc == 0, err
    assert "repaired batch 00000 (checksum)" in out
    after = by_id(store.load_dataset(d, status="all"))
    cols = [c for c in before.columns if c != "wall_s"]
    pd.testing.assert_frame_equal(after[cols], before[cols])
    rc, out, err = run(capsys, "dataset", "status", "--dir", str(d))
    assert rc == 0 and "all present and whole" in out

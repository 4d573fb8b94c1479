"""benchmarks.gpu_verify's stage runner on the CPU: stages in order, each booked and packed as it ends, a failed
or unfitting stage left for the next call, and a resumed call that runs only what is left."""

from __future__ import annotations

import json
import sys
import tarfile

from benchmarks import gpu_verify


def _table(tmp_path):
    ok = [sys.executable, "-c", "import pathlib, sys; pathlib.Path(sys.argv[1], 'x.csv').write_text('1')", "{out}"]
    flag = tmp_path / "fail_once"
    flaky = [sys.executable, "-c", "import pathlib, sys; p = pathlib.Path(sys.argv[1]); "
             "sys.exit(0 if p.exists() else (p.write_text('') or 3))", str(flag)]
    return [("first", 30, [ok], "writes x.csv"), ("flaky", 30, [flaky], "fails on its first call"),
            ("long", 10_000, [ok], "does not fit a short budget")]


def test_stages_are_booked_packed_and_resumed(tmp_path, capsys):
    out1 = tmp_path / "call1"
    assert gpu_verify.main(["--out", str(out1), "--budget", "600"], table=_table(tmp_path)) == 1
    assert json.loads((out1 / "r" / "done.json").read_text()) == ["first"]
    assert (out1 / "r" / "first" / "x.csv").read_text() == "1"
    with tarfile.open(out1 / "results.tgz") as tar:
        names = tar.getnames()
    assert "./first/x.csv" in names and "./flaky/log.txt" in names
    assert "still to run: flaky, long" in capsys.readouterr().out

    # the next call resumes from the first call's pack: the finished stage is not run again
    out2 = tmp_path / "call2"
    (out1 / "r" / "first" / "x.csv").write_text("kept")
    gpu_verify._pack(out1 / "r", out1)
    assert gpu_verify.main(["--out", str(out2), "--resume", str(out1 / "results.tgz")], table=_table(tmp_path)) == 0
    assert json.loads((out2 / "r" / "done.json").read_text()) == ["first", "flaky", "long"]
    assert (out2 / "r" / "first" / "x.csv").read_text() == "kept"
    assert "still to run: none" in capsys.readouterr().out


def test_the_default_stages_start_with_the_cuda_tests():
    names = [s[0] for s in gpu_verify.stages("card")]
    assert names[:4] == ["tests", "throughput", "passes", "env-fast"]
    assert all(timeout <= 300 for _, timeout, _, _ in gpu_verify.stages("card"))
    assert gpu_verify.main(["--list"]) == 0

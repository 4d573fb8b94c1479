"""The GPU verification: the CUDA tests of the GPU paths first, then the measurements, in priority order (not a
timed test; run it on a machine with a CUDA GPU).

    python -m benchmarks.gpu_verify --out DIR [--resume DIR_OR_TGZ] [--budget SECONDS] [--stages NAME ...]

Every stage writes under DIR/r/<stage>/ (its log and the CSV/Markdown files of the script it runs) and, when it
ends, is booked in DIR/r/done.json and the whole of DIR/r packed into DIR/results.tgz: a call cut short keeps what
it finished. ``--resume`` takes the DIR/r (or results.tgz) of an earlier call, keeps the stages it finished and
runs the rest; ``--budget`` starts a stage only while its kill timeout fits in the seconds left, so a device call
of fixed length ends with a clean pack. The default order (``--list`` prints it with the timeouts):

1. ``tests``: the CUDA tests of the paths CPU CI cannot check (agreement with the CPU, the API and ledgers, batched
   == single and graph replay, SPH basics, the column level);
2. ``throughput``: the full multiphase substep at 262k and 1M particles against Warp's example in the same call,
   with the per-pass timing at 1M (benchmarks.gpu_throughput);
3. ``passes``: the packed / capped / uncapped neighbour-pass variants at 1M (tools.gather_layout);
4. ``env-fast``, ``env-paper``: env rates at N = 1, 16, 64, 256 of ``column`` and ``surface_flux`` (one run), then of
   ``paper`` (benchmarks.env_throughput);
5. ``ladder``: the speed/accuracy ladder on the GPU (benchmarks.speed_accuracy);
6. ``skin``, ``lanes``, ``neighbour-build``: the measurements behind the GPU defaults (docs/performance.md "What the
   GPU defaults are").

Stages run only when named: ``sizes`` (64k..4M), ``reorder`` (by cell every 16 / 64 substeps), ``long-paper`` (a
1000-step episode, resumable across calls from the checkpoint in its folder).

Results are not written into benchmarks/results/: copy or merge them in (``benchmarks.gpu_throughput
--import-results DIR``; the env rates' rows by preset, n_envs, device and machine).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tarfile
import time
from pathlib import Path

PY = sys.executable


def _m(module: str, *args: str) -> list[str]:
    return [PY, "-m", module, *args]


def _cuda(machine: str, sub: str = "") -> list[str]:
    """The measuring scripts' device, machine and output arguments: the stage's folder, or a part of it."""
    return ["--device", "cuda:0", "--machine", machine, "--out", "{out}" + (f"/{sub}" if sub else "")]


def _thr(machine: str, sub: str = "") -> list[str]:
    return _m("benchmarks.gpu_throughput", *_cuda(machine, sub))


def stages(machine: str) -> list[tuple[str, int, list[list[str]], str]]:
    """(name, kill timeout [s], commands, what it runs) in priority order; ``{out}`` in a command is the stage's
    folder."""
    def cuda(sub: str = "") -> list[str]:
        return _cuda(machine, sub)

    def thr(sub: str = "") -> list[str]:
        return _thr(machine, sub)

    return [
        ("tests", 300, [[PY, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/test_agreement.py",
                         "tests/test_api.py", "tests/test_sph_basics.py", "tests/test_column.py",
                         "tests/test_batched.py"]],
         "CUDA tests: agreement, API and ledgers, SPH basics, column, batched == single, graph replay"),
        ("throughput", 150, [thr() + ["--particles", "262144", "1048576"]],
         "the substep at 262k and 1M particles against Warp's example, per pass at 1M"),
        ("passes", 90, [_m("tools.gather_layout", *cuda(), "--particles", "1048576", "--max-registers")],
         "packed / capped / uncapped neighbour passes at 1M"),
        ("env-fast", 150, [_m("benchmarks.env_throughput", *cuda(), "--presets", "column", "surface_flux",
                              "--n-envs", "1", "16", "64", "256", "--steps", "400", "--max-seconds", "12")],
         "env rates of column and surface_flux, N = 1..256"),
        ("env-paper", 150, [_m("benchmarks.env_throughput", *cuda(), "--presets", "paper", "--n-envs", "1", "16",
                               "64", "256", "--steps", "4", "--max-seconds", "4")],
         "env rates of paper, N = 1..256"),
        ("ladder", 240, [_m("benchmarks.speed_accuracy", *cuda())], "the speed/accuracy ladder"),
        ("skin", 150, [thr(f"skin-{s}") + ["--particles", "262144", "1048576", "--skip-example", "--skin", s]
                       for s in ("0", "0.2")], "the substep with Verlet skins 0 and 0.2 h (0.1: throughput)"),
        ("lanes", 150, [thr(f"lanes-{n}") + ["--particles", "3757", "23064", "65824", "--skip-example", "--lanes", n]
                        for n in ("1", "8", "32")], "the substep of small scenes with 1, 8 and 32 lanes"),
        ("neighbour-build", 90, [_m("tools.neighbor_build", *cuda(), "--particles", "1048576")],
         "the box list build against the 27-cell stencil at 1M"),
    ]


def extra_stages(machine: str) -> list[tuple[str, int, list[list[str]], str]]:
    """Stages run only when named (``--stages``): other sizes, reordering, a long episode (resumable from the
    checkpoint it leaves in its folder: pass that call's pack to ``--resume``)."""
    def thr(sub: str) -> list[str]:
        return _thr(machine, sub)

    return [
        ("sizes", 300, [thr("all") + ["--particles", "65536", "262144", "1048576", "4194304"]],
         "the substep at 64k..4M against the example"),
        ("reorder", 200, [thr(f"sort-{n}") + ["--particles", "262144", "1048576", "--skip-example", "--sort-interval",
                                              n] for n in ("16", "64")],
         "the substep reordered by cell every 16 and 64 substeps"),
        ("long-paper", 580, [_m("benchmarks.extremes", *_cuda(machine), "--sph-steps", "1000", "--max-seconds",
                                "520", "--checkpoint-dir", "{out}/ckpt", "--only", "paper: 1 world")],
         "a 1000-step paper episode (benchmarks.extremes), resumable from its checkpoint"),
    ]


def _pack(r: Path, out: Path) -> None:
    tmp = out / "results.tgz.tmp"
    with tarfile.open(tmp, "w:gz") as tar:
        tar.add(r, arcname=".")
    os.replace(tmp, out / "results.tgz")


def _resume(src: Path, r: Path) -> list[str]:
    """Copy an earlier call's results (a folder or results.tgz) into ``r``; returns the stages it finished."""
    if src.is_dir():
        shutil.copytree(src, r, dirs_exist_ok=True)
    elif src.is_file():
        with tarfile.open(src) as tar:
            tar.extractall(r, filter="data")
    else:
        raise SystemExit(f"--resume: {src} is neither a folder nor a results.tgz")
    done = r / "done.json"
    return json.loads(done.read_text()) if done.exists() else []


def main(argv=None, table=None) -> int:
    """Run the stages (``table``: :func:`stages` of $ICECARVE_MACHINE); exit status 0 when every stage run
    passed."""
    machine = os.environ.get("ICECARVE_MACHINE", "gpu")
    default = stages(machine) if table is None else table
    extra = extra_stages(machine) if table is None else []
    names = [s[0] for s in default + extra]
    ap = argparse.ArgumentParser(prog="python -m benchmarks.gpu_verify", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.environ.get("OUT"), help="output folder (default: $OUT)")
    ap.add_argument("--resume", default=None, help="an earlier call's DIR/r or results.tgz")
    ap.add_argument("--budget", type=float, default=None, help="seconds this call may take (stages that would not "
                    "fit in what is left by their timeout are left for the next call)")
    ap.add_argument("--stages", nargs="+", default=None, choices=names, metavar="NAME",
                    help=f"stages to run, in priority order (default: {', '.join(s[0] for s in default)}; also "
                         f"{', '.join(s[0] for s in extra) or 'none'})")
    ap.add_argument("--list", action="store_true", help="print the stages and exit")
    args = ap.parse_args(argv)
    if args.list:
        for name, timeout, _, what in default + extra:
            print(f"{name:16s} {timeout:4d} s  {what}{'' if name in (s[0] for s in default) else ' (when named)'}")
        return 0
    table = default if args.stages is None else [s for s in default + extra if s[0] in args.stages]
    if not args.out:
        ap.error("no output folder: pass --out DIR or set $OUT")
    if args.budget is not None and not args.budget > 0:
        ap.error(f"--budget must be > 0 seconds, got {args.budget}")
    out = Path(args.out).resolve()
    r = out / "r"
    r.mkdir(parents=True, exist_ok=True)
    done = _resume(Path(args.resume), r) if args.resume else []
    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ, PYTHONUNBUFFERED="1", ICECARVE_TEST_DEVICE="cuda:0",
               PYTHONPATH=os.pathsep.join([str(root)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    t0 = time.monotonic()
    wanted = [s for s in table if s[0] not in done]
    status = 0
    for name, timeout, commands, what in wanted:
        left = None if args.budget is None else args.budget - (time.monotonic() - t0)
        if left is not None and left < timeout:
            print(f"[{time.strftime('%T')}] {name}: left for the next call ({left:.0f} s left, timeout {timeout} s)")
            continue
        d = r / name
        d.mkdir(exist_ok=True)
        print(f"[{time.strftime('%T')}] {name}: {what}", flush=True)
        start = time.monotonic()
        rc = 0
        with open(d / "log.txt", "w") as log:
            for cmd in commands:
                cmd = [c.replace("{out}", str(d)) for c in cmd]
                log.write("$ " + " ".join(cmd) + "\n")
                log.flush()
                remaining = timeout - (time.monotonic() - start)
                try:
                    rc = subprocess.run(cmd, cwd=root, env=env, stdout=log, stderr=subprocess.STDOUT,
                                        timeout=max(1.0, remaining)).returncode
                except subprocess.TimeoutExpired:
                    rc = 124
                    log.write(f"\nkilled after the stage's {timeout} s\n")
                if rc != 0:
                    break
        tail = (d / "log.txt").read_text().strip().splitlines()[-3:]
        print(f"[{time.strftime('%T')}] {name}: exit {rc} after {time.monotonic() - start:.0f} s; "
              + " | ".join(tail), flush=True)
        if rc == 0:
            done.append(name)
            (r / "done.json").write_text(json.dumps(done))
        else:
            status = 1
        _pack(r, out)
    left = [s[0] for s in table if s[0] not in done]
    print(f"done: {', '.join(done) or 'none'}; still to run: {', '.join(left) or 'none'}")
    return status


if __name__ == "__main__":
    sys.exit(main())

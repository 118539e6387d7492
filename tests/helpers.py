"""What several test modules share: running the real command line, and reading JSON as a strict parser does."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "cablequad.cli"]
ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}  # the child inherits PYTHONPATH (this checkout's code)


def cablequad(*args, cwd=None, timeout=None):
    """Run ``python -m cablequad.cli ARGS`` from the repository root (or ``cwd``); the completed process."""
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, cwd=cwd or ROOT, env=ENV,
                          timeout=timeout)


def _refuse(name):
    raise ValueError(f"not JSON: {name}")


def strict_json(text: str):
    """``json.loads`` that refuses ``NaN``, ``Infinity`` and ``-Infinity`` (Python's parser accepts them)."""
    return json.loads(text, parse_constant=_refuse)


def read_json(path: Path):
    """The strictly parsed JSON file at ``path``."""
    return strict_json(Path(path).read_text())


# The fuzz tests' profile: ``CABLEQUAD_FUZZ=long`` for 20 times the examples of the default (``ci``) one.
FUZZ_LONG = os.environ.get("CABLEQUAD_FUZZ") == "long"


def report_fuzz_counts(module: str, counts) -> None:
    """Append a fuzz module's counts (cases tried, contract held, ...) as a JSON line to the file named by
    ``CABLEQUAD_FUZZ_REPORT``, when it is set."""
    path = os.environ.get("CABLEQUAD_FUZZ_REPORT")
    if path:
        with open(path, "a") as fh:
            fh.write(json.dumps({"module": module, "profile": "long" if FUZZ_LONG else "ci", **counts}) + "\n")


def resume_after_kill(cmd: list, out: Path) -> dict:
    """After a CLI campaign ``cmd`` writing to ``out`` was killed: check nothing was committed, run it again with
    ``--resume out``, check it succeeds and leaves no staging folder; its ``summary.json``."""
    assert not (out / "summary.json").exists()  # nothing was committed
    r = subprocess.run([*cmd, "--resume", str(out)], capture_output=True, text=True, env=ENV, timeout=600)
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []  # the killed run's stage is gone
    return summary

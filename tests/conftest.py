"""Fixtures shared by the test modules; helpers they share live in importable modules
next to this file (``sweep_helpers``), never in a test module."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import sweep_helpers
from hypothesis import settings

from wmr_mujoco.signals import COLUMNS, WIDTH

# The README's test command and CI draw the same examples on every run ("ci": derandomized,
# no example database), so a commit that changes nothing cannot turn the suite red.
# `pytest --hypothesis-profile=explore` draws new examples and remembers failing ones.
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False, max_examples=1000, print_blob=True)
settings.load_profile("ci")


def pytest_configure(config: pytest.Config) -> None:
    """pytest-xdist's workers ignore SIGINT (their controller takes Ctrl-C), and an ignored
    signal is inherited by every process a test starts: the tests of Ctrl-C need Python's
    own handler, in the test process and in its children."""
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def dask_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A real Dask scheduler and two worker processes on 127.0.0.1 for the whole session
    (skipped without Dask); yields the scheduler address."""
    pytest.importorskip("distributed")
    with sweep_helpers.local_cluster(tmp_path_factory.mktemp("dask")) as address:
        yield address


class Faults:
    """Faulty jobs for :func:`wmr_mujoco.sweep.run_batch` (see ``sweep_helpers``)."""

    def __init__(self, tmp: Path) -> None:
        self._tmp = tmp

    def raise_in(self, run_id: str) -> sweep_helpers.RaiseIn:
        """The run ``run_id`` raises."""
        return sweep_helpers.RaiseIn(run_id)

    def die_once(self, run_id: str) -> sweep_helpers.DieOnce:
        """The process of the run ``run_id`` dies on the first attempt only."""
        return sweep_helpers.DieOnce(run_id, self._tmp / f"died-{run_id}")

    def die_always(self, run_id: str) -> sweep_helpers.DieAlways:
        """The process of the run ``run_id`` dies on every attempt."""
        return sweep_helpers.DieAlways(run_id)


@pytest.fixture
def faults(tmp_path_factory: pytest.TempPathFactory) -> Faults:
    """Fault injection: jobs that fail on purpose for one run, passed as ``job=``."""
    return Faults(tmp_path_factory.mktemp("faults"))


# --- logs (recording) -----------------------------------------------------------------

JS_DIR = Path(__file__).parent / "js"


def _synthetic_rows(n: int, *, dt: float = 1e-3, seed: int = 0) -> np.ndarray:
    """``(n, WIDTH)`` rows: time ``k dt``, a smooth pose of Pc and of the reference, and
    full-precision random numbers of every magnitude in every other column."""
    rng = np.random.default_rng(seed)
    rows = rng.normal(size=(n, WIDTH)) * 10.0 ** rng.integers(-6, 3, size=(n, WIDTH))
    t = np.arange(n) * dt
    rows[:, COLUMNS["t"]] = t[:, None]
    pose = np.column_stack([0.3 + np.sin(t), 0.5 * t, 0.2 * t])
    rows[:, COLUMNS["pose"]] = pose
    rows[:, COLUMNS["q_r"]] = pose + 0.01
    return rows


@pytest.fixture
def synthetic_rows() -> Callable[..., np.ndarray]:
    """The row maker: ``synthetic_rows(n, dt=1e-3, seed=0)``."""
    return _synthetic_rows


@pytest.fixture(scope="session")
def model_xml() -> str:
    """The MJCF of the default robot (paper parameters, ball caster)."""
    from wmr_mujoco import model
    from wmr_mujoco.params import RobotParams

    return model.to_xml(RobotParams())


@pytest.fixture(scope="session")
def node_modules() -> Path:
    """``tests/js/node_modules`` (``npm ci`` there, as ``.ci/run`` does); skips without it."""
    if shutil.which("node") is None:
        pytest.skip("node is not installed (.ci/run installs it)")
    modules = JS_DIR / "node_modules"
    if not (modules / "@mcap" / "core").is_dir():
        pytest.skip(f"no {modules}: run `npm ci` in {JS_DIR} (.ci/run does)")
    return modules


@pytest.fixture(scope="session")
def mcap_check() -> str | None:
    """The path of shared/tools/mcap-check's script if .ci/run installed it, else None."""
    checker = os.environ.get("WMR_MCAP_CHECK")
    return checker if checker and shutil.which("node") else None


# --- file systems ------------------------------------------------------------------


@pytest.fixture
def tmpfs(tmp_path: Path) -> Iterator[object]:
    """``mount(size, readonly=False) -> Path``: a real tmpfs, unmounted afterwards; the test is
    skipped (with the reason) where this process may not mount."""
    mounted: list[Path] = []

    def mount(size: str, *, readonly: bool = False) -> Path:
        point = tmp_path / f"mnt{len(mounted)}"
        point.mkdir()
        opts = f"size={size}" + (",ro" if readonly else "")
        proc = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(point)],
                              capture_output=True, text=True, check=False)  # fmt: skip
        if proc.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here (needs root): {proc.stderr.strip()}")
        mounted.append(point)
        return point

    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    yield mount
    for point in mounted:
        subprocess.run(["umount", "-l", str(point)], check=False)

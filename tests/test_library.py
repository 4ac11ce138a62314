"""ipp-opt as a library inside other programs: light imports, logging instead of prints,
``-v`` / ``--quiet`` / ``--version``, one BLAS thread per mission that is given back."""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import subprocess
import sys

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

import formulations
from ipp_opt import Scenario
from ipp_opt._threads import casadi_blas
from ipp_opt.cli import main, version
from ipp_opt.planning.mission import run_mission

SHORT_BUDGET_S = 20.0  # a greedy mission of one or two replans: about a second
REPLAN_LOGGER = "ipp_opt.planning.mission"


def _fresh_modules(code: str) -> dict:
    """Run ``code`` in a fresh interpreter; returns ``{module: imported?}`` for the
    heavy modules after it."""
    probe = (
        f"{code}\nimport json, sys\n"
        "print(json.dumps({m: m in sys.modules for m in "
        "('matplotlib', 'matplotlib.pyplot', 'cma', 'casadi', 'toppra', 'scipy.stats')}))"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=120
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_importing_the_planner_imports_neither_pyplot_nor_cma():
    seen = _fresh_modules(
        "import ipp_opt.planning, formulations\n"
        "import ipp_opt.planning.mission, ipp_opt.planning.planner, ipp_opt.planning.cmaes\n"
        "formulations.get('time-varying-global')"
    )
    assert seen == dict.fromkeys(seen, False)


def test_cma_is_imported_by_the_first_cmaes_run_only():
    seen = _fresh_modules(
        "import numpy as np\n"
        "from ipp_opt.planning.cmaes import CMAES\n"
        "from ipp_opt.planning.parts import OptimisationProblem\n"
        "import sys; assert 'cma' not in sys.modules\n"
        "CMAES(iterations=2, popsize=4).minimise(OptimisationProblem("
        "lambda x: float((x ** 2).sum()), np.ones((2, 3)), np.ones(2, bool), "
        "np.full(3, -5.0), np.full(3, 5.0), np.random.default_rng(0)))"
    )
    assert seen["cma"]


def test_version(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"ipp-opt {version()}"
    assert version().count(".") >= 1


def _short_mission(tmp_path, *options):
    return [
        *options,
        "mission",
        "--formulation",
        "information-none",
        "--budget",
        str(SHORT_BUDGET_S),
        "--no-reference",
        "--rate",
        "5",
        "--out",
        str(tmp_path / "m"),
    ]


def test_verbose_shows_one_line_per_replan_on_stderr(tmp_path, capsys):
    assert main(_short_mission(tmp_path, "-v")) == 0
    err = capsys.readouterr().err
    lines = [s for s in err.splitlines() if "replan" in s]
    summary = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert len(lines) == len(summary["replans"]) >= 1
    assert all(s.startswith("ipp-opt mission: info: information-none replan ") for s in lines)
    assert "debug" not in err  # -v is INFO; -vv adds DEBUG


def test_verbose_after_the_command_and_twice_gives_debug(tmp_path, capsys):
    assert main([*_short_mission(tmp_path, "-v"), "-v"]) == 0
    err = capsys.readouterr().err
    assert "ipp-opt mission: debug: information-none seed 0: mission done" in err
    assert "toppra" not in err  # other libraries' records stay at WARNING


def test_quiet_prints_nothing_on_stderr(tmp_path, capsys):
    assert main([*_short_mission(tmp_path, "--quiet"), "--progress"]) == 0  # quiet wins
    captured = capsys.readouterr()
    assert captured.err == ""
    assert "wrote" in captured.out  # results still go to stdout


def test_quiet_and_verbose_exclude_each_other(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--quiet", "formulations", "-v"])
    assert stop.value.code == 2
    assert "--quiet and --verbose" in capsys.readouterr().err


def test_main_leaves_logging_as_it_found_it(tmp_path, capsys):
    root, library = logging.getLogger(), logging.getLogger("ipp_opt")
    before = (list(root.handlers), root.level, library.level)
    assert main(["-vv", "formulations"]) == 0
    assert (list(root.handlers), root.level, library.level) == before


def test_a_mission_logs_one_record_per_replan(caplog):
    scenario = dataclasses.replace(Scenario(), budget_s=SHORT_BUDGET_S)
    with caplog.at_level(logging.DEBUG, logger="ipp_opt"):
        result = run_mission(scenario, formulations.get("information-none"), seed=1)
    replans = [r for r in caplog.records if hasattr(r, "replan")]
    assert [r.replan for r in replans] == list(result.replans)
    assert all(r.name == REPLAN_LOGGER and r.levelno == logging.INFO for r in replans)
    assert all(f"t = {r.replan.t:.1f} s" in r.getMessage() for r in replans)


def test_the_library_adds_only_a_null_handler():
    handlers = logging.getLogger("ipp_opt").handlers
    assert handlers and all(isinstance(h, logging.NullHandler) for h in handlers)


def _blas_threads() -> dict:
    return {(i["internal_api"], i["filepath"]): i["num_threads"] for i in threadpool_info()}


def test_run_mission_uses_one_thread_and_gives_the_limits_back():
    scenario = dataclasses.replace(Scenario(), budget_s=SHORT_BUDGET_S)
    inside = []
    with threadpool_limits(limits=2):
        before = _blas_threads()
        assert before  # numpy's BLAS is loaded, so there is something to limit
        run_mission(
            scenario,
            formulations.get("information-none"),
            seed=0,
            progress=lambda t: inside.append(_blas_threads()),
        )
        after = _blas_threads()  # a BLAS the mission loaded (scipy's) was not there to limit
        assert {lib: after.get(lib) for lib in before} == before
    assert inside and all(set(d.values()) == {1} for d in inside)


def test_casadis_own_blas_runs_one_thread_in_a_mission_and_is_given_back():
    # CasADi's wheels link IPOPT and MUMPS to an OpenBLAS of their own that threadpoolctl
    # does not see; a mission sets it to one thread as well, and restores it
    lib = casadi_blas()
    if lib is None:
        pytest.skip("this CasADi bundles no OpenBLAS of its own")
    original = lib.openblas_get_num_threads()
    lib.openblas_set_num_threads(2)
    before = lib.openblas_get_num_threads()  # 2, or what this machine allows
    if before == 1:
        lib.openblas_set_num_threads(original)
        pytest.skip("this machine's CasADi BLAS runs one thread whatever it is told")
    inside = []
    try:
        run_mission(
            dataclasses.replace(Scenario(), budget_s=SHORT_BUDGET_S),
            formulations.get("information-none-nlp"),
            seed=0,
            progress=lambda t: inside.append(lib.openblas_get_num_threads()),
        )
        assert lib.openblas_get_num_threads() == before
    finally:
        lib.openblas_set_num_threads(original)
    assert inside and set(inside) == {1}


_MISSION_DIGEST = """
import dataclasses, hashlib
import formulations
from ipp_opt import suite
from ipp_opt.planning.mission import run_mission
scenario = dataclasses.replace(suite.load("l-shaped-nofly"), budget_s=130.0)
r = run_mission(scenario, formulations.get("information-none-nlp"), seed=0)
print(hashlib.sha256(r.images.tobytes() + r.logodds.tobytes()).hexdigest())
"""


@pytest.mark.slow
def test_a_mission_is_bit_for_bit_the_same_whatever_blas_threads_the_process_starts_with():
    # a process started without OPENBLAS_NUM_THREADS=1 (ipp-opt mission, sweep --jobs 1,
    # a script) flew this mission with MUMPS on every core, and its timing NLP differed
    # in the last bits from a sweep worker's from the fifth replan on
    digests = set()
    for threads in (None, "1"):
        env = {
            k: v
            for k, v in os.environ.items()
            if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
        }
        if threads is not None:
            env.update(OPENBLAS_NUM_THREADS=threads, OMP_NUM_THREADS=threads)
        done = subprocess.run(
            [sys.executable, "-c", _MISSION_DIGEST],
            env=env,
            capture_output=True,
            text=True,
            check=True,
            timeout=600,
        )
        digests.add(done.stdout.strip().splitlines()[-1])
    assert len(digests) == 1


@pytest.mark.parametrize("terminal", [False, True])
def test_the_progress_bar_is_shown_only_on_a_terminal(tmp_path, capsys, monkeypatch, terminal):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: terminal)
    assert main(_short_mission(tmp_path)) == 0
    assert ("mission time" in capsys.readouterr().err) == terminal


def test_exclusive_lock_refuses_a_second_holder_and_releases(tmp_path):
    from ipp_opt._files import exclusive_lock

    lock = tmp_path / ".lock"
    with exclusive_lock(lock, "--out 'x'"):
        with pytest.raises(ValueError, match="--out 'x' is in use"):
            with exclusive_lock(lock, "--out 'x'"):
                pass
    with exclusive_lock(lock, "--out 'x'"):  # released at the end of the block
        pass
    assert lock.is_file() and lock.read_bytes() == b""

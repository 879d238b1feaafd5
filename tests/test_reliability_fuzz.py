"""Fuzzing the input a user can type (issue 29): scene and study TOML files and command lines
are generated from the option definitions (fenics_fibers.solver.options, the steps and
length rules), each with valid, out-of-range, non-finite and wrongly typed values. Every
run must either succeed or end with exit status 2 or 3 and one error line, within a time
bound; no other exception may escape. Runs in this process (``fenics_fibers.cli.main``). The draws are derandomised (the same
examples on every run, so CI is reproducible); to explore, set ``FUZZ_EXPLORE=1`` (random
draws, a new set each run)."""

from __future__ import annotations

import json
import math
import os
import signal
import time
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

from fenics_fibers.cli import main  # noqa: E402
from fenics_fibers.errors import InputError  # noqa: E402
from fenics_fibers.io.msh import write_msh  # noqa: E402
from fenics_fibers.network import LatticeParameters, generate_network  # noqa: E402
from fenics_fibers.network.shapes import straight_beam  # noqa: E402
from fenics_fibers.solver.options import SOLVER_OPTIONS  # noqa: E402

TIME_BOUND = 60.0  # s per generated run
DERANDOMIZE = not os.environ.get("FUZZ_EXPLORE")  # the same draws on every run unless exploring


def toml_value(v) -> str:  # noqa: ANN001
    """A Python value as a TOML literal."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return "inf" if v == math.inf else "-inf" if v == -math.inf else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(type(v))


def values_for(key: str, bad: bool = True) -> st.SearchStrategy:
    """Values for a solver option: inside its range, or (``bad``) at and past its limits and of
    wrong types."""
    spec = SOLVER_OPTIONS[key]
    junk = st.sampled_from(["x", True, [1.0], -1, 0, 1e300, float("nan"), float("inf")])
    lo = spec.low if spec.low is not None else 1e-6
    hi = spec.high if spec.high is not None else 10.0
    if spec.kind is bool:
        good, wrong = st.booleans(), junk
    elif spec.kind is str:
        choices = spec.choices if isinstance(spec.choices, tuple) else ("inertia", "lm", "qn")
        good, wrong = st.sampled_from(list(choices)), st.one_of(st.sampled_from(["", "wolfe", "LM"]), junk)
    elif spec.kind is int:
        good = st.integers(int(max(lo, 1)), int(min(hi, 50)))
        wrong = st.one_of(st.sampled_from([int(lo) - 1, int(hi) * 10 + 1, -abs(int(hi))]), junk)
    else:
        good = st.floats(min_value=max(lo, 1e-12), max_value=min(hi, 1.0), allow_nan=False)
        if key in ("rtol", "atol"):
            good = st.sampled_from([1e-10, 1e-8, 1e-12])
        if key in ("initial_step", "min_step"):
            good = st.sampled_from([1e-5, 1e-3, 0.1, 0.5])
        if key == "max_step":  # a legal max_step far below 1e-3 is a long run, not a hang (budget: test_reliability)
            good = st.sampled_from([1e-3, 0.1, 0.5])
        wrong = st.one_of(st.sampled_from([lo - 1, hi * 10, -abs(hi), 0.0]), junk)
    return st.one_of(good, wrong) if bad else good


def check_outcome(code, err: str, elapsed: float, out: Path) -> None:  # noqa: ANN001
    """Success, or exit 2/3 with one error line; within the time bound; meta.json is not
    left at "running"."""
    hypothesis.event(f"exit {code}")
    assert code in (0, 2, 3), (code, err)
    lines = [x for x in err.splitlines() if x.strip() and "warning" not in x]
    if lines and lines[0].startswith("usage:"):  # argparse: its usage block, then one error line
        lines = [x for x in lines if "error:" in x]
    if code == 0:
        assert not [x for x in lines if "error" in x], err
    else:
        assert len(lines) == 1 and "error" in lines[0], err
    assert "Traceback" not in err
    assert elapsed < TIME_BOUND, elapsed
    meta = out / "meta.json"
    if meta.exists():
        assert json.loads(meta.read_text())["status"] in ("complete", "failed")


def _too_long(signum, frame) -> None:  # noqa: ANN001
    raise TimeoutError(f"the run did not end within {2 * TIME_BOUND} s")


def run_main(argv: list[str], capsys) -> tuple[int, str, float]:  # noqa: ANN001
    """Run the CLI in-process; a run that does not end within twice the time bound fails
    the test (an alarm interrupts it) instead of hanging the suite."""
    t0 = time.perf_counter()
    previous = signal.signal(signal.SIGALRM, _too_long)
    signal.alarm(int(2 * TIME_BOUND))
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse: a malformed option
        code = exc.code
    except TimeoutError as exc:  # name the input, so that the case can be rerun by hand
        files = [Path(a) for a in argv if str(a).endswith(".toml") and Path(a).is_file()]
        raise TimeoutError(f"{exc}: {' '.join(map(str, argv))}" + "".join(
            f"\n--- {f}\n{f.read_text()}" for f in files)) from None
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, capsys.readouterr().err, time.perf_counter() - t0


@pytest.fixture(scope="module")
def beam(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzzbeam")
    write_msh(straight_beam(10.0, 4, 0.1), d / "beam.msh")
    return d / "beam.msh"


SCENE_KEYS = ["rtol", "max_iterations", "line_search", "max_rotation_step", "initial_step", "min_step",
              "max_step", "linear_solver", "predictor", "descent", "descent_iterations", "lag_jacobian"]

good_steps = st.sampled_from(["values = [0.5, 1.0]", "values = [1.0]", "end = 1.0\ncount = 2", "end = 0.5"])
bad_steps = st.one_of(
    st.lists(st.sampled_from([0.25, 0.5, 1.0, -1.0, 0.0, float("nan"), float("inf")]), max_size=4).map(
        lambda v: f"values = {toml_value(v)}"),
    st.tuples(st.sampled_from([1.0, -1.0, float("inf")]), st.sampled_from([0, -3, 10**9])).map(
        lambda p: f"end = {toml_value(p[0])}\ncount = {p[1]}"),
    st.just("values = [1.0]\ncount = 3"), st.just("count = 3"))
good_force = st.sampled_from(["1e-6*t", "1e-6*max(t, 0.1)", "1e-6*t**2", "1e-6*sin(pi*t/2)", "0.0"])
bad_force = st.sampled_from(["1e-6/t", "1e-6*log(t)", "1e-6*(t - 0.6)**0.5", "sin(t, t)", "inf", "exp(900*t)",
                             "__import__('os')", "t.real", "1e-6*sqrt(0.3 - t)"])


@st.composite
def scenes(draw):  # noqa: ANN001, ANN201
    """A scene with at most one bad part (often none): a solver key, the steps, the load or the radius."""
    bad = draw(st.sampled_from([None, None, None, "steps", "force", "radius", *SCENE_KEYS]))
    keys = draw(st.lists(st.sampled_from(SCENE_KEYS), unique=True, max_size=4))
    if bad in SCENE_KEYS and bad not in keys:
        keys.append(bad)
    solver = {k: draw(values_for(k, bad=(k == bad))) for k in keys}
    steps = draw(bad_steps if bad == "steps" else good_steps)
    force = draw(bad_force if bad == "force" else good_force)
    radius = draw(st.sampled_from([150.0, 1e-5, -0.1]) if bad == "radius" else st.sampled_from([0.1, 0.05]))
    return solver, steps, force, radius


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck), derandomize=DERANDOMIZE)
@given(case=scenes())
def test_fuzz_scene_files(tmp_path_factory, beam, capsys, case):
    solver, steps, force, radius = case
    d = tmp_path_factory.mktemp("fz")
    body = "\n".join(f"{k} = {toml_value(v)}" for k, v in solver.items())
    scene = d / "scene.toml"
    scene.write_text(f'[mesh]\nfile = "{beam}"\nradius = {toml_value(radius)}\n\n'
                     '[[support]]\ngroup = "root"\ncomponents = ["all"]\n\n'
                     f'[[load]]\ngroup = "tip"\nforce = [0.0, {json.dumps(force)}, 0.0]\n\n'
                     f"[steps]\n{steps}\n\n[solver]\n{body}\n")
    code, err, elapsed = run_main(["solve", scene, "--out", d / "out"], capsys)
    check_outcome(code, err, elapsed, d / "out")
    if code == 2:
        assert str(scene) in err or "--out" in err, err


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzznet")
    return write_msh(generate_network(LatticeParameters(cells=3, cell_size=5.0, z=3.7, jitter=1.0, seed=2)),
                     d / "net.msh")


@settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck), derandomize=DERANDOMIZE)
@given(opts=st.fixed_dictionaries({}, optional={
    "--rtol": st.sampled_from(["1e-10", "10", "-1", "nan", "1e-20", "abc"]),
    "--record-every": st.sampled_from(["0.01", "1e-9", "-1", "x", "0.02"]),
    "--max-strain": st.sampled_from(["0.01", "0.02", "-0.01", "0", "abc", "1e9"]),
    "--probes": st.sampled_from(["0", "2", "-1", "1000", "a"]),
    "--probe-method": st.sampled_from(["tangent", "", ",", "foo", "tangent,tangent"]),
    "--radius": st.sampled_from(["0.15", "300", "-1", "1e-9", "nan"]),
    "--max-rotation-step": st.sampled_from(["0.5", "7", "0"]),
    "--descent": st.sampled_from(["inertia", "lm", "bfgs"]),
}))
def test_fuzz_stretch_command_lines(tmp_path_factory, tiny, capsys, opts):
    d = tmp_path_factory.mktemp("fc")
    opts.setdefault("--max-strain", "0.02")
    if opts["--max-strain"] in ("0.01", "0.02", "-0.01"):
        opts.setdefault("--record-every", "0.01")
    opts.setdefault("--probes", "0")
    argv = ["stretch", tiny, "--no-progress", "--no-fields", "--out", d / "out"]
    for k, v in opts.items():
        argv += [f"{k}={v}"]  # "=": values starting with "-" stay values
    code, err, elapsed = run_main(argv, capsys)
    check_outcome(code, err, elapsed, d / "out")
    if code == 2 and "usage:" not in err:
        assert "error:" in err


study_values = {
    "z": st.sampled_from([[3.7], [3.7, 3.7], [], [1.0], [20.0], "x"]),
    "diameter": st.sampled_from([[0.3], [300.0], [0.3, 0.30000001], [-1.0], [0.0]]),
    "seeds": st.sampled_from([[1], [-1], [1, 1], [1.5], []]),
    "probes": st.sampled_from([[2], [-2], [1, 2, 3], ["a"]]),
    "max_strain": st.sampled_from([0.02, 0.0, -1.0, 10.0, float("nan")]),
    "record_every": st.sampled_from([0.01, 1e-9, 0.0, -0.01]),
    "model": st.sampled_from(["reissner", "euler"]),
    "element": st.sampled_from(["P1P1", "Q7"]),
    "probe_method": st.sampled_from([["tangent"], [], ["tangnet"]]),
    "grips": st.sampled_from(["sliding", "glued"]),
}


@settings(max_examples=80, deadline=None, suppress_health_check=list(HealthCheck), derandomize=DERANDOMIZE)
@given(study=st.fixed_dictionaries({}, optional=study_values),
       solver=st.fixed_dictionaries({}, optional={k: values_for(k)
                                                  for k in ("rtol", "initial_step", "min_step", "descent")}),
       cells=st.sampled_from([None, 3, 1, 100, "x"]))
def test_fuzz_study_files(tmp_path_factory, study, solver, cells):
    """A study file either loads (then every run's parameters were checked) or raises an
    InputError naming the file; nothing else escapes. Parsing only: no run is started."""
    from fenics_fibers.scenes.study import load_study

    d = tmp_path_factory.mktemp("fs")
    base = {"preset": "tiny", "z": [3.7], "diameter": [0.3], "seeds": [1], "probes": [2],
            "max_strain": 0.02, "record_every": 0.01, **study}
    text = "[study]\n" + "\n".join(f"{k} = {toml_value(v)}" for k, v in base.items())
    if cells is not None:
        text += f"\n\n[network]\ncells = {toml_value(cells)}"
    if solver:
        text += "\n\n[solver]\n" + "\n".join(f"{k} = {toml_value(v)}" for k, v in solver.items())
    path = d / "study.toml"
    path.write_text(text + "\n")
    try:
        s = load_study(path)
    except InputError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)
        return
    assert s.runs() and len({r.name for r in s.runs()}) == len(s.runs())

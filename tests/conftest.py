"""Test-wide settings and the fixtures several test files share.

Layout
------
The tests mirror the packages, unit and integration tests apart:

- ``tests/unit/<package>/`` for ``relax``, ``baselines``, ``uncertainty`` and ``studies``: one
  package's functions, on small simulated or bundled data;
- ``tests/integration/``: the command line, the notebooks and end-to-end runs on the real (NAO)
  data;
- ``tests/test_architecture.py``: the import graph (dependencies one way, no cycles).

Tests use the public API (the names a module's ``__all__`` or the package exports). A test that
is about a private kernel (a Gram matrix, a stacked linear system, a printed table) imports it
by its underscore name and says so in its docstring (``private kernel: ...``).

Shared data
-----------
Simulated data come from :mod:`studies.simulate` (the paper's section 3.1 simulator, the fixed
designs and noise draws of the efficiency and coverage checks), never from a study module under
``studies/catalog/``. The fixtures below build what several files construct alike once a
session: the NAO data (:func:`relax.io.load_nao`), its halves and their default fits, and the
paper's simulations by seed. They are shared, so a test must not change them;
:class:`relax.data.CalibrationData` is a frozen dataclass whose arrays are read-only, and a
:class:`studies.simulate.Simulation` is frozen too (its truth and ``B_true`` arrays are not
read-only: only read them).

BLAS threads
------------
The workloads here are many small matrix operations (stacks of 3x3..16x16), for which
multithreaded BLAS costs more in synchronisation than it gains: on a busy 2-core machine it made
them 5-40x slower. One BLAS thread is set before numpy is first imported (an explicit setting in
the environment wins).
"""

import functools
import os

import pytest

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


@pytest.fixture(scope="session")
def nao():
    """The NAO data of Ma et al. (2018), :func:`relax.io.load_nao` (read once a session)."""
    from relax.io import load_nao

    return load_nao()


@pytest.fixture(scope="session")
def nao_halves(nao):
    """``nao_halves(seed)``: ``nao.split(0.5, rng=seed)``, the (calibration, held-out) halves."""
    return functools.cache(lambda seed: nao.split(0.5, rng=seed))


@pytest.fixture(scope="session")
def nao_fit(nao_halves):
    """``nao_fit(seed, init="auto")``: ``calibrate(nao_halves(seed)[0], init=init)``, once a
    session (the held-out tests of several files fit the same halves).

    NAO's head rotations nearly share one axis and the library says so with a warning; it is
    silenced here, so a test of that warning calibrates by itself. An
    :class:`relax.estimate.Estimate` is frozen: only read it.
    """
    import warnings

    from relax.calibrate import calibrate

    @functools.cache
    def fit(seed, init="auto"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return calibrate(nao_halves(seed)[0], init=init)

    return fit


@pytest.fixture(scope="session")
def paper_sim():
    """``paper_sim(n, m, seed, noise=TABLE2)``: ``simulate(n, m, noise, rng=seed)``, once a session.

    The paper's section 3.1 simulation (:func:`studies.simulate.simulate`) with an integer seed,
    so that equal arguments give equal data.
    """
    from studies.simulate import TABLE2, simulate

    @functools.cache
    def build(n, m, seed, noise=TABLE2):
        if not isinstance(seed, int):
            raise TypeError(f"Expected an integer seed, got {type(seed).__name__}")
        return simulate(n, m, noise, rng=seed)

    return build


@pytest.fixture(scope="session")
def fixed_b_crb():
    """The Cramér-Rao bound (18x18) of B-only noise (``B_ONLY``) on ``fixed_design(30, seed=0)``.

    The bound of the efficiency study's "fixed-b" scenario at size 30, noise level 1.
    """
    from studies.simulate import B_ONLY, fixed_design, noise_model
    from uncertainty.laplace import cramer_rao_bound

    sim = fixed_design(30, seed=0)
    A, _, C = sim.data.measurements()  # the 30 joint and 30 hand-eye rows, as the ML refiner
    crb = cramer_rao_bound(A, C, sim.truth, noise_model(B_ONLY.scaled(1.0)))
    crb.setflags(write=False)  # shared by the tests of a session
    return crb

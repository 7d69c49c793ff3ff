"""Initializers by name: a plug-in registry filled from the ``axbycz.initializers`` entry points.

Every initializer has the signature ``(data, **options) -> Estimate`` and is described by an
:class:`Initializer`: its function, a summary, a reference and its declared
:class:`Requirements`. Packages publish theirs as entry points in their ``pyproject.toml``::

    [project.entry-points."axbycz.initializers"]
    my-method = "my_package.my_method:INITIALIZER"

each naming an :class:`Initializer` object defined next to the method. Entry points rather than
registration on import, because they need no import to be found: ``calibrate(data, init="dq")``
works for a user who imported ``relax`` alone, a third-party package joins by being installed,
and the core never names a method's module. The entry points are read on the first lookup;
:func:`register_initializer` adds one at run time (a notebook, a test).

The core reads only the declared requirements (:meth:`Requirements.check`, and
``motion_groups`` in the identifiability checks), never a method's name or its module.

``init="auto"`` (the default of :func:`relax.calibrate` and of every command) is chosen by the same
declarations, in :func:`auto_plan`: the candidates are the initializers that declare an
``auto_rank`` (lowest first); each is *eligible* when the data have every held-still group its
:class:`Requirements` name and at least its ``min_measurements`` joint measurements. The first
eligible candidate is run, and when it fails (raises ``ValueError``, degenerate motions included)
the next is tried, visibly (:class:`relax.errors.InitializerFallbackWarning`). The shipped ranks
give ``dq`` (needs a hand-eye group) first, then the certified ``sdp``, then ``wu`` and ``kron``;
``sdp-xy``, ``prob1`` and ``prob2`` declare none and are used only when named.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from .chain.model import DEFAULT_CHAIN, Chain
from .errors import DegenerateMotionError

__all__ = [
    "Initializer",
    "Requirements",
    "register_initializer",
    "get_initializer",
    "initializers",
    "refresh",
    "names",
    "ENTRY_POINT_GROUP",
    "HELD_STILL",
    "AUTO",
    "auto_plan",
]

#: The ``init`` value that chooses the initializer from the data (see :func:`auto_plan`).
AUTO = "auto"

#: The entry-point group initializers are published under.
ENTRY_POINT_GROUP = "axbycz.initializers"
#: The held-still groups (named by the constant measurement, as in :mod:`relax.data`), in words.
HELD_STILL = {
    "A": "a hand-eye group (measurements with the navigation robot held still: "
    "`A_he`, `B_he`, `C_he`)",
    "C": "a C-fixed group (measurements with the operation robot held still: "
    "`A_fc`, `B_fc`, `C_fc`)",
    "B": "a B-fixed group (measurements with the tool held still in the tracker: `A_fb`, `B_fb`, "
    "`C_fb`)",
}


@dataclass(frozen=True)
class Requirements:
    """What an initializer needs of a data set, declared when it is registered.

    Attributes
    ----------
    min_measurements : int
        Fewest joint measurements it accepts (each gives six equations for 18 unknowns).
    held_still : tuple of str
        Held-still groups that must be present (``"A"``, ``"C"``, ``"B"``, see :mod:`relax.data`).
    motion_groups : tuple of str
        Held-still groups whose relative motions it solves a hand-eye problem from: the
        motion-spread findings about them (:mod:`relax.diagnostics`) are errors for it.
    given_Z : bool
        It accepts option ``Z`` in place of the Z it computes from the held-still groups alone
        (so a consensus stage over subsets of joint measurements computes that Z once).
    chains : tuple of str
        The chains it solves (:class:`relax.chain.Chain` equations, normalised): by default
        ``"A X B = Y C Z"`` alone, whose data set is a :class:`relax.data.CalibrationData`;
        ``"*"`` for every chain of the chain engine. An initializer of another chain is called
        ``function(data, chain=..., **options)`` with a :class:`relax.chain.ChainData` and
        returns a :class:`relax.chain.ChainEstimate`.
    """

    min_measurements: int = 3
    held_still: tuple[str, ...] = ()
    motion_groups: tuple[str, ...] = ()
    given_Z: bool = False
    chains: tuple[str, ...] = (DEFAULT_CHAIN,)

    def serves(self, chain) -> bool:
        """Whether it solves ``chain`` (a :class:`relax.chain.Chain`): named, or ``"*"`` for any
        chain but the default one (which has its own data model, held-still groups included)."""
        if chain.is_default:
            return DEFAULT_CHAIN in self.chains
        return "*" in self.chains or chain.equation in self.chains

    def __post_init__(self):
        unknown = sorted(set(self.held_still + self.motion_groups) - set(HELD_STILL))
        if unknown:
            raise ValueError(
                f"Expected held-still groups among {sorted(HELD_STILL)}, got {unknown}"
            )

    def missing(self, data, kinds=None):
        """The held-still groups of ``kinds`` (default ``held_still``) that ``data`` lacks."""
        return [
            k for k in (self.held_still if kinds is None else kinds) if not data.has_held_still(k)
        ]

    def unmet(self, data, name):
        """Why ``data`` cannot be given to initializer ``name`` (one sentence), or None."""
        missing = [HELD_STILL[k] for k in self.missing(data)]
        if missing:
            return f"{name!r} needs {' and '.join(missing)}, and this data set has none"
        if data.n < self.min_measurements:
            return (
                f"{name!r} needs at least {self.min_measurements} joint measurements, "
                f"and this data set has {data.n}"
            )
        return None

    def check(self, data, name):
        """Raise when ``data`` lacks what initializer ``name`` declared.

        Raises
        ------
        ValueError
            A required held-still group is missing (each missing group named).
        DegenerateMotionError
            Fewer than ``min_measurements`` joint measurements.
        """
        missing = [HELD_STILL[k] for k in self.missing(data)]
        if missing:
            raise ValueError(
                f"Initializer {name!r} needs {' and '.join(missing)}, and this data set has none"
            )
        if data.n < self.min_measurements:
            raise DegenerateMotionError(
                f"Expected at least {self.min_measurements} joint "
                f"measurements for init {name!r}, got {data.n}"
            )


@dataclass(frozen=True)
class Initializer:
    """A named initializer: ``function(data, **options) -> Estimate`` with what it needs."""

    name: str
    function: Callable
    summary: str
    reference: str
    requirements: Requirements = field(default_factory=Requirements)
    #: Preference of ``init="auto"`` (lowest first, see :func:`auto_plan`); None: only when named.
    auto_rank: int | None = None
    #: A cheaper stand-in whose estimates are the hypotheses of the consensus stage's subsets
    #: (:func:`relax.robust.consensus`; its requirements set the subset size); None: this one.
    consensus: Initializer | None = None

    def __call__(self, data, **options):
        return self.function(data, **options)

    def check(self, data):
        """:meth:`Requirements.check` under this initializer's name."""
        self.requirements.check(data, self.name)


_REGISTRY: dict[str, Initializer] = {}
_entry_points_read = False


def _from_entry_point(ep):
    spec = ep.load()
    if not isinstance(spec, Initializer) or spec.name != ep.name:
        raise ValueError(
            f"Expected entry point {ep.name!r} ({ep.value}) to name an Initializer "
            f"called {ep.name!r}, got {spec!r}"
        )
    return spec


def refresh():
    """Read the entry points again (after installing a plug-in into a running interpreter).

    A name registered already (by :func:`register_initializer` or an earlier read) is kept.
    """
    global _entry_points_read
    for ep in _published():
        if ep.name in _REGISTRY:
            continue
        try:
            _REGISTRY[ep.name] = _from_entry_point(ep)
        except ImportError:  # an optional method whose dependencies are not installed
            continue
    _entry_points_read = True


def _published():
    # importlib.metadata is imported here: it costs ~50 ms, and the CLI's start-up needs none of it
    from importlib.metadata import entry_points

    return entry_points(group=ENTRY_POINT_GROUP)


def names():
    """The names of the registered and the published initializers, sorted, without importing any
    method's module (``axbycz --help`` lists them; :func:`initializers` loads them all).

    A published method whose module cannot be imported (an optional dependency missing) is named
    here, and dropped by :func:`initializers`.
    """
    return sorted(set(_REGISTRY) | {ep.name for ep in _published()})


def _registry():
    if not _entry_points_read:
        refresh()
    return _REGISTRY


def register_initializer(spec: Initializer, replace=False):
    """Register ``spec`` under ``spec.name``.

    Raises
    ------
    ValueError
        When the name is taken and ``replace`` is False.
    """
    if not isinstance(spec, Initializer):
        raise ValueError(f"Expected `spec` to be an Initializer, got {type(spec).__name__}")
    if spec.name in _registry() and not replace:
        raise ValueError(f"An initializer named {spec.name!r} is already registered")
    _REGISTRY[spec.name] = spec


def get_initializer(name) -> Initializer:
    """The initializer registered as ``name``."""
    spec = _registry().get(name)
    if spec is None:
        raise ValueError(f"Expected `init` to be one of {sorted(initializers())}, got {name!r}")
    return spec


def initializers() -> dict[str, Initializer]:
    """The registered initializers, by name."""
    return dict(_registry())


def auto_plan(data, chain=None):
    """The initializers ``init="auto"`` tries on ``data``, in order, and those it skips.

    Candidates are the registered initializers with an ``auto_rank`` that serve ``chain``
    (:meth:`Requirements.serves`; default ``"A X B = Y C Z"``), lowest rank first (ties by
    name); a candidate is eligible when :meth:`Requirements.unmet` finds nothing wanting.

    Returns
    -------
    eligible : list of Initializer
        To be tried in this order until one succeeds.
    skipped : list of dict
        ``{"name", "reason"}`` for each candidate whose requirements ``data`` does not meet.

    Raises
    ------
    DegenerateMotionError
        When no candidate is eligible (each one's reason named: a missing held-still group or
        its fewest joint measurements).
    """
    # None is the default chain: the initializers of another chain ("*") are not its candidates
    chain = Chain.parse(DEFAULT_CHAIN) if chain is None else chain
    ranked = sorted(
        (
            s
            for s in _registry().values()
            if s.auto_rank is not None and s.requirements.serves(chain)
        ),
        key=lambda s: (s.auto_rank, s.name),
    )
    eligible, skipped = [], []
    for spec in ranked:
        reason = spec.requirements.unmet(data, spec.name)
        if reason is None:
            eligible.append(spec)
        else:
            skipped.append({"name": spec.name, "reason": reason})
    if not eligible:
        why = "; ".join(s["reason"] for s in skipped) or "no initializer declares an auto_rank"
        raise DegenerateMotionError(
            f"Expected data that an initializer of init='auto' accepts: {why}"
        )
    return eligible, skipped

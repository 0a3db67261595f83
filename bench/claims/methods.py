"""The curves the claims compare (``bench.claims``): each :class:`Method` (a controller in
one call mode, pair form, configuration and implementation) and each :class:`Pair` of an
APF method with a CBF method that claims (a)-(c) judge (docs/METHODS.md section 9)."""

from __future__ import annotations

from dataclasses import dataclass

from bench.tables.schema import NA


@dataclass(frozen=True)
class Method:
    """One curve of Fig. TimeCompare: a controller in one call mode (and pair form), in
    one implementation (``impl``: python, or compiled; METHODS.md 4.6)."""

    key: str
    label: str
    controller: str
    mode: str
    pairs: str = NA  # cbf-central's pair form (neighbours, all, certified); NA otherwise
    impl: str = "python"
    decompose: str = NA  # "on": cbf-central's python decomposed call (METHODS.md 4.3)
    # one configuration named outright (the strongest single one, bench.claims.strongest):
    # (solver, warm) and the first pass it is measured on; None: the default configuration
    config: tuple[str, str] | None = None
    from_pass: int = 0
    free_check: str = NA  # cbf-distributed's free check: "on" (METHODS.md 4.4); NA: off


APF_CENTRAL = Method("apf-central", "APF centralized", "apf", "centralized")
APF_DISTRIBUTED = Method("apf-distributed", "APF distributed", "apf", "distributed")
CBF_CENTRAL = Method("cbf-central", "CBF centralized", "cbf-central", "centralized", "neighbours")
CBF_CENTRAL_ALL = Method(
    "cbf-central-all", "CBF centralized, all pairs", "cbf-central", "centralized", "all"
)
CBF_CENTRAL_CERTIFIED = Method(
    "cbf-central-certified",
    "CBF centralized, all pairs (R*-sparse)",
    "cbf-central",
    "centralized",
    "certified",
)
CBF_DISTRIBUTED = Method("cbf-distributed", "CBF distributed", "cbf-distributed", "distributed")
# the python path of the compiled call's algorithm: the decomposed QP (METHODS.md 4.3)
CBF_CENTRAL_DECOMPOSED = Method(
    "cbf-central-decomposed",
    "CBF centralized, decomposed",
    "cbf-central",
    "centralized",
    "neighbours",
    decompose="on",
)
# The strongest distributed CBF: a robot whose rows hold at v_hat takes it without a solve.
CBF_DISTRIBUTED_FREE = Method(
    "cbf-distributed-free",
    "CBF distributed, free check",
    "cbf-distributed",
    "distributed",
    free_check="on",
)
METHODS = (
    APF_CENTRAL,
    APF_DISTRIBUTED,
    CBF_CENTRAL,
    CBF_CENTRAL_ALL,
    CBF_CENTRAL_CERTIFIED,
    CBF_CENTRAL_DECOMPOSED,
    CBF_DISTRIBUTED,
    CBF_DISTRIBUTED_FREE,
)
CBF_CENTRAL_FORMS = (CBF_CENTRAL, CBF_CENTRAL_ALL, CBF_CENTRAL_CERTIFIED, CBF_CENTRAL_DECOMPOSED)
# The compiled implementations (cbf-central's: its decomposed call, METHODS.md 4.3).
APF_CENTRAL_COMPILED = Method(
    "apf-central-compiled", "APF centralized, compiled", "apf", "centralized", impl="compiled"
)
APF_DISTRIBUTED_COMPILED = Method(
    "apf-distributed-compiled", "APF distributed, compiled", "apf", "distributed", impl="compiled"
)
CBF_DISTRIBUTED_COMPILED = Method(
    "cbf-distributed-compiled",
    "CBF distributed, compiled",
    "cbf-distributed",
    "distributed",
    impl="compiled",
)
CBF_CENTRAL_COMPILED = Method(
    "cbf-central-compiled",
    "CBF centralized, compiled",
    "cbf-central",
    "centralized",
    "neighbours",
    impl="compiled",
)
CBF_DISTRIBUTED_FREE_COMPILED = Method(
    "cbf-distributed-free-compiled",
    "CBF distributed, free check, compiled",
    "cbf-distributed",
    "distributed",
    impl="compiled",
    free_check="on",
)
COMPILED_METHODS = (
    APF_CENTRAL_COMPILED,
    APF_DISTRIBUTED_COMPILED,
    CBF_CENTRAL_COMPILED,
    CBF_DISTRIBUTED_COMPILED,
    CBF_DISTRIBUTED_FREE_COMPILED,
)
ALL_METHODS = (*METHODS, *COMPILED_METHODS)


@dataclass(frozen=True)
class Pair:
    """One comparison of an APF method with a CBF method in one mode (claims (a)-(c))."""

    mode: str
    apf: Method
    cbf: Method

    @property
    def like(self) -> bool:
        """Both methods in one implementation (a verdict's pairing; else context)."""
        return self.apf.impl == self.cbf.impl

    @property
    def impl(self) -> str:
        """'python', 'compiled' (both) or 'compiled APF' (a CBF form with no compiled impl)."""
        if self.apf.impl == self.cbf.impl:
            return self.apf.impl
        return f"{self.apf.impl} APF"

    @property
    def label(self) -> str:
        """The CBF method's label, naming the APF's impl when it differs."""
        if self.apf.impl == self.cbf.impl:
            return self.cbf.label
        return f"{self.cbf.label} / APF {self.apf.impl}"


# The comparisons per mode: python; both compiled (cbf-central's neighbour form, its
# decomposed call); the compiled APF against each python cbf-central form (context: a
# mixed pairing); distributed, python and both compiled, each against the default CBF and its
# free check (the strongest distributed CBF, METHODS.md 4.4).
CENTRAL_PAIRS = (
    *(Pair("centralized", APF_CENTRAL, cbf) for cbf in CBF_CENTRAL_FORMS),
    Pair("centralized", APF_CENTRAL_COMPILED, CBF_CENTRAL_COMPILED),
    *(Pair("centralized", APF_CENTRAL_COMPILED, cbf) for cbf in CBF_CENTRAL_FORMS),
)
DISTRIBUTED_PAIRS = (
    Pair("distributed", APF_DISTRIBUTED, CBF_DISTRIBUTED),
    Pair("distributed", APF_DISTRIBUTED, CBF_DISTRIBUTED_FREE),
    Pair("distributed", APF_DISTRIBUTED_COMPILED, CBF_DISTRIBUTED_COMPILED),
    Pair("distributed", APF_DISTRIBUTED_COMPILED, CBF_DISTRIBUTED_FREE_COMPILED),
)

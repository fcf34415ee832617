"""Template parameter sets: every key a system needs, to be replaced by the values of your own wire and structure.

``sma-opt params template SYSTEM [--out FILE]`` writes one; ``sma-opt params check FILE --system SYSTEM``
checks a filled-in file (units, ranges, and that no key the system needs is missing). The values are the
dissertation's set for the system (:data:`TEMPLATE_BASES`), so a template loads and runs as it is; each
entry's ``source`` says where its value came from and that it is to be replaced. Units are SI (m, Pa, K,
W, ohm m); ``sma-opt params show FILE`` prints them in the field's units (mm, um, MPa, GPa, N/mm).
"""

from __future__ import annotations

from sma_opt.parameters import Parameter, ParameterSet, load_parameters
from sma_opt.systems import UnknownSystemError, system_class

#: The built-in set whose values fill each system's template.
TEMPLATE_BASES: dict[str, str] = {"single_spring": "furst2012_single_spring", "opposing": "furst2012_opposing",
                                  "nozzle": "furst2012_nozzle"}


def template_keys(system: str) -> tuple[str, ...]:
    """The keys of ``system``'s template: those it needs (:meth:`WireSystem.required_keys`), then those it reads if given."""
    cls = system_class(system)
    return (*cls.required_keys(), *cls.optional_keys)


def template(system: str) -> ParameterSet:
    """A parameter set with every key ``system`` needs, at the values of its dissertation set (SI).

    Raises
    ------
    UnknownSystemError
        For a system without a template (the message names those with one).
    """
    if system not in TEMPLATE_BASES:
        raise UnknownSystemError(f"no parameter template for system '{system}'; templates: {', '.join(TEMPLATE_BASES)}")
    base = load_parameters(TEMPLATE_BASES[system])
    entries = {}
    for key in template_keys(system):
        entry = base.entry(key)
        entries[key] = Parameter(entry.value, entry.unit, f"TEMPLATE, replace with your value (here {base.name}: {entry.source})")
    return ParameterSet(
        name=f"my_{system}",
        source=f"template for the {system} system (sma-opt params template {system}): replace every value",
        entries=entries,
        description=f"Every key the {system} system needs, at the values of {base.name} ({base.source}). Replace them with "
                    "your wire's and structure's, in SI units (m, Pa, K, W, ohm m); give the set your own name and source. "
                    "docs/tutorial.md says which constants follow the wire's diameter.",
    )


def check_for_system(params: ParameterSet, system: str, origin: str | None = None) -> None:
    """Raise MissingParameterError naming every key ``system`` needs that ``params`` lacks (and ``origin``, the file).

    Values, units and ranges are checked when a set is loaded (:func:`sma_opt.parameters.load_parameters`).
    """
    from sma_opt.errors import MissingParameterError

    try:
        system_class(system)(params).check_parameters()
    except MissingParameterError as exc:
        if origin is None:
            raise
        raise MissingParameterError(f"{origin}: {exc}", exc.missing) from None

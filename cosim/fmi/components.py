"""Which adapter runs a component: FMI 2.0 as it is, FMI 3.0 through :mod:`cosim.fmi.fmi3`.

The master reads every FMU's model description with ``fmpy.read_model_description``
and hands it to :func:`master_view`, which returns what the master works with: an FMI
3.0 co-simulation description becomes its FMI 2.0 view
(:func:`cosim.fmi.fmi3.flat_model_description`), anything else is returned as it is for the
master's own check (FMI 2.0 co-simulation and model exchange); an FMI 3.0
model-exchange description gets the same view. :func:`create_instance` makes the
instance object of a co-simulation component for that view:
:class:`cosim.fmi.fmi2.FMUInstance` for FMI 2.0, :class:`cosim.fmi.fmi3.FMI3Instance` for
FMI 3.0; :func:`create_model_exchange_instance` that of a model-exchange component:
:class:`cosim.fmi.fmi2_me.ModelExchangeInstance` for FMI 2.0,
:class:`cosim.fmi.fmi3_me.FMI3ModelExchangeInstance` for FMI 3.0.
"""
from __future__ import annotations

from cosim.errors import CosimError
from cosim.fmi.fmi2 import FMUInstance

__all__ = ["master_view", "create_instance", "create_model_exchange_instance", "refuse_out_of_process",
           "why_not_carried"]


def master_view(component: str, source: str, md):
    """The model description the master uses for ``component`` (FMU ``source``).

    Raises
    ------
    CosimError
        For an FMI 3.0 FMU with neither co-simulation nor model exchange, or one using
        what the adapter cannot run (:class:`cosim.fmi.fmi3.UnsupportedFMI3Error`), naming the component.
    """
    version = md.fmiVersion or "?"
    if not version.startswith("3."):
        return md
    if md.coSimulation is None and md.modelExchange is None:
        kinds = [k for k, i in (("scheduled execution", getattr(md, "scheduledExecution", None)),) if i is not None]
        raise CosimError(f"component {component!r}: {source} is FMI {version} "
                         f"({' and '.join(kinds) or 'no interface type'}, neither co-simulation nor model exchange); "
                         "this master runs FMI 3.0 FMUs as co-simulation or model exchange only")
    from cosim.fmi.fmi3 import flat_model_description

    return flat_model_description(component, md)


def why_not_carried(md, name: str):
    """Why the FMU of ``md`` (a description from :func:`master_view`) has ``name`` but the master's view does not:
    a sentence to follow the variable's name (an FMI 3.0 Binary variable, "is a Binary variable, and Binary
    variables are not carried by this master ..."), or None if the FMU has no such variable either."""
    why = getattr(md, "why_not_carried", None)
    return why(name) if why is not None else None


def _fmi3_refusal(name: str) -> str:
    return (f"component {name!r} is an FMI 3.0 FMU: it cannot run out of process (the proxy of cosim.fmi.proxy speaks "
            "FMI 2.0); run it in the master's process (drop it from out_of_process)")


def refuse_out_of_process(names, model_descriptions) -> None:
    """Raise :class:`CosimError` if a component named to run out of process is an FMI 3.0 FMU."""
    from cosim.fmi.fmi3 import FlatModelDescription

    for name in names:
        if isinstance(model_descriptions.get(name), FlatModelDescription):
            raise CosimError(_fmi3_refusal(name))


def create_instance(name: str, md, unzipdir: str, log_capacity: int = 500,
                    out_of_process: bool = False) -> FMUInstance:
    """The instance object of a co-simulation component, for a description from :func:`master_view`."""
    from cosim.fmi.fmi3 import FlatModelDescription, FMI3Instance

    if isinstance(md, FlatModelDescription):
        if out_of_process:
            raise CosimError(_fmi3_refusal(name))
        return FMI3Instance(name, md, unzipdir, log_capacity)
    return FMUInstance(name, md, unzipdir, log_capacity, out_of_process=out_of_process)


def create_model_exchange_instance(name: str, md, unzipdir: str, log_capacity: int, settings):
    """The instance object of a model-exchange component (the master integrates it), for a description from
    :func:`master_view` and its :class:`~cosim.fmi.fmi2_me.ModelExchangeSettings`."""
    from cosim.fmi.fmi3 import FlatModelDescription
    from cosim.fmi.fmi2_me import ModelExchangeInstance

    if isinstance(md, FlatModelDescription):
        from cosim.fmi.fmi3_me import FMI3ModelExchangeInstance

        return FMI3ModelExchangeInstance(name, md, unzipdir, log_capacity, settings)
    return ModelExchangeInstance(name, md, unzipdir, log_capacity, settings)

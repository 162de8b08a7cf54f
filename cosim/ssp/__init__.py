"""Read, write, pack and validate SSP 1.0 system structures (``.ssp``, ``.ssd``, ``.ssv``).

The data model is a set of plain dataclasses (:class:`SystemStructure`,
:class:`System`, :class:`Component`, :class:`Connector`, :class:`Connection`,
:class:`ParameterBinding`, :class:`ParameterSet`, ...) that knows SSP and nothing
of the models behind it. :func:`read_ssd` reads an ``.ssp`` archive, an unpacked SSP
folder or a bare ``.ssd``; :func:`write_ssd` / :func:`write_ssv` write them back
(a read-write round trip keeps every element the data model holds, including
foreign annotations, verbatim); :func:`pack_ssp` builds an archive by the SSP
packaging rules; :func:`validate_ssd`, :func:`validate_ssv` and :func:`validate_ssp`
check files against the normative SSP 1.0 XSDs that FMPy ships under
``fmpy/ssp/schema`` and return readable problems instead of raising.

Parameter values are resolved here as SSP defines them
(:func:`binding_assignments`): bindings later in document order override earlier
ones at the same level, and system-level bindings override component-level ones; a
binding's ``prefix`` is prepended to every name of its source. Run-time parameter
sets (:func:`load_parameter_sets`) come after all of the SSD's own bindings; their
names are hierarchical, ``component.variable``. A value for a system's
parameter connector stays the connector's; the master passes it on through the
connections, and a parameter so fed takes it over any value given directly
(:func:`cosim.master.parameters.resolve_values`).

Annotations
-----------
The master reads its own annotation, ``type="org.stewart-cosim"``, from the
``DefaultExperiment``, the top-level ``System`` or the SSD root (first found)::

    <ssc:Annotation type="org.stewart-cosim">
      <sc:MasterAlgorithm xmlns:sc="urn:stewart-cosim:ssp:1"
                          stepSize="0.0005" scheme="gauss-seidel">
        <sc:Step component="plant"/>        <!-- optional Gauss-Seidel order -->
        <sc:Step component="controller"/>
        <sc:Step component="excitation"/>
        <sc:OutOfProcess component="controller" timeout="60"/>  <!-- optional, see cosim.fmi.proxy -->
      </sc:MasterAlgorithm>
    </ssc:Annotation>

A component's own ``org.stewart-cosim`` annotation, ``<sc:ModelExchange solver="cvode"/>``,
asks for that component to be integrated by the master as FMI 2.0 model exchange
(:mod:`cosim.fmi.fmi2_me`).

When it is absent, the step size is taken from OSP's
``com.opensimulationplatform`` (``osp:FixedStepAlgorithm/@baseStepSize``) or
OMSimulator's ``org.openmodelica`` (``oms:FixedStepMaster/@stepSize``) annotation
if present. Every other annotation is kept as XML text and written back unchanged.

Nested systems (``ssd:System`` in ``ssd:Elements``, to any depth) are read and
flattened (:func:`flatten_system`): the master steps one system whose components
carry their paths as names (``SuT.edrive_mass``), so nesting costs nothing per step;
the nested form is kept (:attr:`SystemStructure.nested_system`) and written back.
A connection element ``startElement=""`` (as OMSimulator writes it) names the
system itself.

Parameter mappings (``ssd:ParameterMapping``: an ``.ssm`` of the package or inline)
rename and transform the values of their binding (LinearTransformation, Boolean,
Integer and Enumeration mapping transformations) before the binding applies them.

Signal dictionaries (``ssd:SignalDictionaries``, a ``.ssb`` of the package or inline,
and the ``ssd:SignalDictionaryReference`` elements whose connectors are their entries)
are flattened too: every reference to a dictionary (found by name in the system, then
in the enclosing ones) shares its entries, and an entry joins its one writer to each of
its readers by direct connections. They are written back as read.

Limitations (refused with :class:`~cosim.errors.SSPError`, never silently
ignored): parameter bindings and signal dictionaries of other MIME types. A
parameter mapping is read, not written back. Geometry elements are not kept.
"""
from __future__ import annotations

from cosim.ssp.names import (
    CONNECTOR_KINDS, COSIM_ANNOTATION_TYPE, COSIM_NS, DEFAULT_SSD, FMU_MIME_TYPE, NS, OMS_ANNOTATION_TYPE, OMS_NS,
    OSP_ANNOTATION_TYPE, OSP_NS, PARAMETER_SET_MIME_TYPE, VALUE_TYPES
)
from cosim.ssp.model import (
    Annotation, Component, Connection, Connector, DefaultExperiment, DictionaryEntry, LinearTransformation,
    MappingEntry, MasterSettings, Parameter, ParameterAssignment, ParameterBinding, ParameterMapping, ParameterSet,
    SignalDictionary, SignalDictionaryReference, System, SystemStructure, Unit
)
from cosim.ssp.package import SSPPackage
from cosim.ssp.read import read_ssd, read_ssv
from cosim.ssp.mapping import read_ssm, apply_mapping
from cosim.ssp.flatten import flatten_system
from cosim.ssp.write import (
    ssd_to_bytes, ssv_to_bytes, write_ssd, write_ssv, step_size_annotations, master_annotation
)
from cosim.ssp.pack import pack_ssp, pack_folder
from cosim.ssp.validate import validate_ssb, validate_ssd, validate_ssv, validate_ssp, ssp2_as_ssp1
from cosim.ssp.resolve import binding_assignments, load_parameter_sets, find_parameter_set, split_hierarchical_name

__all__ = [
    "NS",
    "COSIM_ANNOTATION_TYPE",
    "COSIM_NS",
    "Unit",
    "Annotation",
    "Connector",
    "LinearTransformation",
    "Connection",
    "Parameter",
    "ParameterSet",
    "ParameterBinding",
    "Component",
    "System",
    "DefaultExperiment",
    "MasterSettings",
    "SystemStructure",
    "ParameterAssignment",
    "SSPPackage",
    "read_ssd",
    "read_ssv",
    "ssd_to_bytes",
    "ssv_to_bytes",
    "write_ssd",
    "write_ssv",
    "pack_ssp",
    "validate_ssd",
    "validate_ssv",
    "validate_ssp",
    "validate_ssb",
    "binding_assignments",
    "load_parameter_sets",
    "find_parameter_set",
    "split_hierarchical_name",
    "step_size_annotations",
    "master_annotation",
    "FMU_MIME_TYPE",
    "pack_folder",
    "flatten_system",
    "read_ssm",
    "apply_mapping",
    "ParameterMapping",
    "MappingEntry",
    "SignalDictionary",
    "SignalDictionaryReference",
    "DictionaryEntry",
    "DEFAULT_SSD",
    "OSP_NS",
    "OMS_NS",
    "CONNECTOR_KINDS",
    "VALUE_TYPES",
    "PARAMETER_SET_MIME_TYPE",
    "ssp2_as_ssp1",
    "OSP_ANNOTATION_TYPE",
    "OMS_ANNOTATION_TYPE",
]

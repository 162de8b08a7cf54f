"""The namespaces, annotation types, MIME types and value kinds of SSP and of the annotations the master reads."""
from __future__ import annotations

NS = {
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
}
#: annotation type of this project's master settings
COSIM_ANNOTATION_TYPE = "org.stewart-cosim"
#: XML namespace of the elements inside that annotation
COSIM_NS = "urn:stewart-cosim:ssp:1"
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OMS_ANNOTATION_TYPE = "org.openmodelica"
OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"

FMU_MIME_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_MIME_TYPE = "application/x-ssp-parameter-set"
DEFAULT_SSD = "SystemStructure.ssd"
VALUE_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")
CONNECTOR_KINDS = ("input", "output", "parameter", "calculatedParameter", "inout")
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"

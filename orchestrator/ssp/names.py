"""What the SSP writer and reader agree on: the namespaces, our annotation's
type, the numbers' text and the names of the system input connectors."""
from __future__ import annotations

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "slfm": "urn:slfm:ssp-annotation:1",
}
ANNOTATION = "org.slfm.scenario"


def q(prefix: str, tag: str) -> str:
    """A tag in Clark notation (``{namespace}tag``)."""
    return f"{{{NS[prefix]}}}{tag}"


def num(x) -> str:
    """A float as xs:double text that reads back to the same float."""
    return repr(float(x))


def source_connector(comp: str, var: str) -> str:
    """The system input connector that stands for the time-varying source of ``comp.var``."""
    return f"{comp}_{var}"

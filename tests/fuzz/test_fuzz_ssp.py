"""Fuzzing the SSP readers: ``.ssv`` parameter sets, ``.ssd`` system structures, packed ``.ssp`` archives.

Contract (``cosim.ssp``): reading a file either gives the data model or raises
:class:`~cosim.errors.SSPError` naming the file (and, where there is one, the element
and line); what was read can be asked for its master settings and its parameter
assignments, and written back, with no other exception.
"""
from __future__ import annotations

import io
import zipfile

import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from lxml import etree

from cosim import ssp as S
from cosim.errors import SSPError
from fuzzkit import FAST, SLOW, hostile_text, variable_names

pytestmark = pytest.mark.filterwarnings("ignore:Duplicate name:UserWarning")  # zips built with repeated names

SSC, SSD, SSV = S.NS["ssc"], S.NS["ssd"], S.NS["ssv"]
NSMAP = {"ssc": SSC, "ssd": SSD, "ssv": SSV}


def q(ns, tag):
    return f"{{{ns}}}{tag}"


def maybe(strategy):
    return st.one_of(st.none(), strategy)


attr_text = st.one_of(hostile_text(20), variable_names())
numberish = st.one_of(st.sampled_from(["0.0005", "1", "-1", "0", "nan", "inf", "-inf", "1e400", "x", "", " 2 "]),
                      hostile_text(12))


def set_attrs(el, attrs):
    for k, v in attrs.items():
        if v is not None:
            el.set(k, v.replace("\x00", "").encode("utf-8", "replace").decode("utf-8") if isinstance(v, str) else v)


def xml_safe(text):
    """Drop what XML cannot hold at all (lxml refuses to build it: not the reader's concern)."""
    return "".join(ch for ch in text if ch in "\t\n\r" or (ord(ch) >= 0x20 and not 0xD800 <= ord(ch) <= 0xDFFF
                                                          and ch not in "\ufffe\uffff"))


attr = attr_text.map(xml_safe)
num = numberish.map(xml_safe)


@st.composite
def units(draw, ns):
    el = etree.Element(q(ns, "Units"), nsmap=NSMAP)
    for _ in range(draw(st.integers(0, 2))):
        u = etree.SubElement(el, q(SSC, "Unit"))
        set_attrs(u, {"name": draw(maybe(attr))})
        if draw(st.booleans()):
            bu = etree.SubElement(u, q(SSC, "BaseUnit"))
            for key in draw(st.lists(st.sampled_from(["kg", "m", "s", "A", "rad", "factor", "offset"]), max_size=3)):
                bu.set(key, draw(num))
    return el


@st.composite
def parameter_set(draw, tag_ns=SSV):
    root = etree.Element(q(tag_ns, "ParameterSet"), nsmap=NSMAP)
    set_attrs(root, {"name": draw(maybe(attr)), "version": draw(maybe(st.sampled_from(["1.0", "2", ""])))})
    params = etree.SubElement(root, q(SSV, "Parameters"))
    for _ in range(draw(st.integers(0, 4))):
        p = etree.SubElement(params, q(SSV, "Parameter"))
        set_attrs(p, {"name": draw(maybe(attr))})
        if draw(st.integers(0, 9)) > 0:
            t = draw(st.sampled_from(["Real", "Integer", "Boolean", "String", "Enumeration", "Binary", "Float"]))
            v = etree.SubElement(p, q(SSV, t))
            set_attrs(v, {"value": draw(maybe(num)), "unit": draw(maybe(attr))})
    if draw(st.booleans()):
        root.append(draw(units(SSV)))
    return root


def check_ssv(data: bytes):
    try:
        ps = S.read_ssv(data, origin="fuzz.ssv")
    except SSPError as e:
        assert "fuzz.ssv" in str(e), str(e)
        return
    for p in ps.parameters:
        assert isinstance(p.name, str) and p.name, p
    S.ssv_to_bytes(ps)
    assert isinstance(S.validate_ssv(data, "fuzz.ssv"), list)


def ssv_bytes(el):
    return etree.tostring(el, xml_declaration=True, encoding="UTF-8")


ssv_inputs = st.one_of(parameter_set().map(ssv_bytes), st.binary(max_size=200),
                       st.text(max_size=200).map(lambda s: s.encode("utf-8")))

SSV_HEAD = f'<ssv:ParameterSet xmlns:ssv="{SSV}" xmlns:ssc="{SSC}" name="p" version="1.0"><ssv:Parameters>'


def ssv_doc(body: str, units: str = "") -> bytes:
    return (SSV_HEAD + body + "</ssv:Parameters>" + units + "</ssv:ParameterSet>").encode()


@FAST
@given(ssv_inputs)
@example(ssv_doc('<ssv:Parameter><ssv:Real value="1"/></ssv:Parameter>'))            # a parameter without a name
@example(ssv_doc('<ssv:Parameter name=""><ssv:Real value="1"/></ssv:Parameter>'))    # an empty name
@example(ssv_doc('<ssv:Parameter name="n"><ssv:Integer value="2147483648"/></ssv:Parameter>'))  # > int32
@example(ssv_doc("", '<ssv:Units><ssc:Unit name="m"><ssc:BaseUnit m="x"/></ssc:Unit></ssv:Units>'))
@example(ssv_doc("", '<ssv:Units><ssc:Unit name="m"><ssc:BaseUnit factor="big"/></ssc:Unit></ssv:Units>'))
@example(ssv_doc("", '<ssv:Units><ssc:Unit><ssc:BaseUnit m="1"/></ssc:Unit></ssv:Units>'))  # unit without name
@example(b'<?xml version="1.0"?><!DOCTYPE x [<!ENTITY a "aaaa">]><x>&a;</x>')
def test_read_ssv(data):
    check_ssv(data)


@pytest.mark.slow
@SLOW
@given(ssv_inputs)
def test_read_ssv_slow(data):
    check_ssv(data)


# ----------------------------------------------------------------------------- SSD
@st.composite
def connectors(draw):
    el = etree.Element(q(SSD, "Connectors"), nsmap=NSMAP)
    for _ in range(draw(st.integers(0, 3))):
        c = etree.SubElement(el, q(SSD, "Connector"))
        set_attrs(c, {"name": draw(maybe(attr)), "kind": draw(maybe(st.sampled_from(
            ["input", "output", "parameter", "calculatedParameter", "inout", "local", ""])))})
        if draw(st.booleans()):
            t = etree.SubElement(c, q(SSC, draw(st.sampled_from(["Real", "Integer", "Boolean", "String", "Enumeration"]))))
            set_attrs(t, {"unit": draw(maybe(attr)), "name": draw(maybe(attr))})
    return el


@st.composite
def bindings(draw):
    el = etree.Element(q(SSD, "ParameterBindings"), nsmap=NSMAP)
    for _ in range(draw(st.integers(0, 2))):
        b = etree.SubElement(el, q(SSD, "ParameterBinding"))
        inline = draw(st.booleans())
        set_attrs(b, {"source": None if inline else draw(st.one_of(attr, st.sampled_from(
            ["resources/p.ssv", "../p.ssv", "/etc/passwd", "file:///x.ssv", "p.ssv"]))),
            "prefix": draw(maybe(attr)), "type": draw(maybe(st.sampled_from(
                ["application/x-ssp-parameter-set", "text/plain"]))),
            "sourceBase": draw(maybe(st.sampled_from(["SSD", "component", "other"])))})
        if inline:
            pv = etree.SubElement(b, q(SSD, "ParameterValues"))
            for _ in range(draw(st.integers(0, 2))):
                pv.append(draw(parameter_set()))
    return el


def annotation(kind, attrs):
    a = etree.Element(q(SSC, "Annotation"), nsmap=NSMAP)
    a.set("type", kind)
    if kind == S.COSIM_ANNOTATION_TYPE:
        m = etree.SubElement(a, f"{{{S.COSIM_NS}}}MasterAlgorithm")
        set_attrs(m, attrs)
    elif kind == "com.opensimulationplatform":
        alg = etree.SubElement(a, f"{{{S.OSP_NS}}}Algorithm")
        fs = etree.SubElement(alg, f"{{{S.OSP_NS}}}FixedStepAlgorithm")
        set_attrs(fs, {"baseStepSize": attrs.get("stepSize")})
    else:
        m = etree.SubElement(a, f"{{{S.OMS_NS}}}FixedStepMaster")
        set_attrs(m, {"stepSize": attrs.get("stepSize")})
    return a


@st.composite
def annotations(draw):
    el = etree.Element(q(SSD, "Annotations"), nsmap=NSMAP)
    for _ in range(draw(st.integers(0, 2))):
        kind = draw(st.sampled_from([S.COSIM_ANNOTATION_TYPE, "com.opensimulationplatform", "org.openmodelica"]))
        el.append(annotation(kind, {"stepSize": draw(maybe(num)),
                                    "scheme": draw(maybe(st.sampled_from(["jacobi", "gauss-seidel", "x", ""])))}))
    return el


@st.composite
def ssd_document(draw):
    root = etree.Element(q(SSD, "SystemStructureDescription"), nsmap=NSMAP)
    set_attrs(root, {"name": draw(maybe(attr)), "version": draw(maybe(st.sampled_from(["1.0", "2.0"])))})
    system = etree.SubElement(root, q(SSD, "System"))
    set_attrs(system, {"name": draw(maybe(attr))})
    if draw(st.booleans()):
        system.append(draw(connectors()))
    if draw(st.booleans()):
        system.append(draw(bindings()))
    elements = etree.SubElement(system, q(SSD, "Elements"))
    names = []
    for _ in range(draw(st.integers(0, 3))):
        tag = draw(st.sampled_from(["Component"] * 4 + ["System", "SignalDictionaryReference", "Other"]))
        e = etree.SubElement(elements, q(SSD, tag))
        name = draw(maybe(attr))
        names.append(name)
        set_attrs(e, {"name": name, "source": draw(maybe(st.one_of(attr, st.just("resources/a.fmu")))),
                      "type": draw(maybe(st.sampled_from(["application/x-fmu-sharedlibrary", "application/x-ssp-package"])))})
        if draw(st.booleans()):
            e.append(draw(connectors()))
        if draw(st.booleans()):
            e.append(draw(bindings()))
    conns = etree.SubElement(system, q(SSD, "Connections"))
    for _ in range(draw(st.integers(0, 3))):
        c = etree.SubElement(conns, q(SSD, "Connection"))
        set_attrs(c, {"startElement": draw(maybe(st.one_of(attr, st.sampled_from([n for n in names if n] or ["a"])))),
                      "startConnector": draw(maybe(attr)), "endElement": draw(maybe(attr)),
                      "endConnector": draw(maybe(attr)),
                      "suppressUnitConversion": draw(maybe(st.sampled_from(["true", "false", "1", "x"])))})
        if draw(st.booleans()):
            lt = etree.SubElement(c, q(draw(st.sampled_from([SSC, SSD])), "LinearTransformation"))
            set_attrs(lt, {"factor": draw(maybe(num)), "offset": draw(maybe(num))})
    if draw(st.booleans()):
        system.append(draw(annotations()))
    if draw(st.booleans()):
        root.append(draw(units(SSD)))
    if draw(st.booleans()):
        de = etree.SubElement(root, q(SSD, "DefaultExperiment"))
        set_attrs(de, {"startTime": draw(maybe(num)), "stopTime": draw(maybe(num))})
        if draw(st.booleans()):
            de.append(draw(annotations()))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


def check_ssd(folder, data: bytes, member_ssv: bytes = b""):
    (folder / "SystemStructure.ssd").write_bytes(data)
    if member_ssv:
        (folder / "resources").mkdir(exist_ok=True)
        (folder / "resources" / "p.ssv").write_bytes(member_ssv)
        (folder / "p.ssv").write_bytes(member_ssv)
    try:
        structure = S.read_ssd(folder)
        structure.settings
        S.binding_assignments(structure)
    except SSPError as e:
        assert "SystemStructure.ssd" in str(e) or "ssv" in str(e), str(e)
        return
    for c in structure.system.components:
        assert isinstance(c.name, str) and c.name, c
        assert all(isinstance(k.name, str) and k.name for k in c.connectors), c.connectors
    for k in structure.system.connectors:
        assert isinstance(k.name, str) and k.name, k
    for c in structure.system.connections:
        assert isinstance(c.start_connector, str) and isinstance(c.end_connector, str), c
    s = structure.settings
    assert s.step_size is None or (s.step_size > 0 and s.step_size < float("inf")), s
    de = structure.default_experiment
    if de is not None:
        for t in (de.start_time, de.stop_time):
            assert t is None or abs(t) < float("inf"), de
    again = S.read_ssd(_write_back(folder, structure))
    assert [c.name for c in again.system.components] == [c.name for c in structure.system.components]


def _write_back(folder, structure):
    out = folder / "again"
    out.mkdir(exist_ok=True)
    S.write_ssd(structure, out / "SystemStructure.ssd")
    for m in ("p.ssv", "resources/p.ssv"):
        if (folder / m).is_file():
            (out / m).parent.mkdir(exist_ok=True)
            (out / m).write_bytes((folder / m).read_bytes())
    return out


SSD_HEAD = (f'<ssd:SystemStructureDescription xmlns:ssd="{SSD}" xmlns:ssc="{SSC}" xmlns:ssv="{SSV}" name="s" '
            'version="1.0">')


def ssd_doc(system_body: str, after: str = "") -> bytes:
    return (SSD_HEAD + '<ssd:System name="sys">' + system_body + "</ssd:System>" + after
            + "</ssd:SystemStructureDescription>").encode()


MASTER = f'<ssc:Annotation type="org.stewart-cosim"><sc:MasterAlgorithm xmlns:sc="{S.COSIM_NS}" '
OSP = (f'<ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm xmlns:osp="{S.OSP_NS}">'
       '<osp:FixedStepAlgorithm baseStepSize="{}"/></osp:Algorithm></ssc:Annotation>')
COMP = '<ssd:Elements><ssd:Component name="a" source="resources/a.fmu"/></ssd:Elements>'

SSD_EXAMPLES = [
    ssd_doc('<ssd:Elements><ssd:Component source="resources/a.fmu"/></ssd:Elements>'),          # no name
    ssd_doc('<ssd:Elements><ssd:Component name="" source="resources/a.fmu"/></ssd:Elements>'),  # empty name
    ssd_doc('<ssd:Connectors><ssd:Connector kind="input"/></ssd:Connectors>'),                   # connector, no name
    ssd_doc(COMP + '<ssd:Connections><ssd:Connection startElement="a" startConnector="y" endElement="a"/>'
            "</ssd:Connections>"),                                                                # no endConnector
    ssd_doc("<ssd:Annotations>" + OSP.format("fast") + "</ssd:Annotations>"),                    # OSP step garbage
    ssd_doc("<ssd:Annotations>" + OSP.format("-1") + "</ssd:Annotations>"),
    ssd_doc("<ssd:Annotations>" + MASTER + 'stepSize="nan"/></ssc:Annotation></ssd:Annotations>'),
    ssd_doc("<ssd:Annotations>" + MASTER + 'stepSize="0"/></ssc:Annotation></ssd:Annotations>'),
    ssd_doc("", '<ssd:DefaultExperiment startTime="inf"/>'),
    ssd_doc("", '<ssd:DefaultExperiment startTime="nan" stopTime="1"/>'),
    ssd_doc("", f'<ssd:Units><ssc:Unit name="mm"><ssc:BaseUnit m="1.5"/></ssc:Unit></ssd:Units>'),
    ssd_doc('<ssd:ParameterBindings><ssd:ParameterBinding source="p.ssv"/></ssd:ParameterBindings>'),  # absent file
    ssd_doc('<ssd:ParameterBindings><ssd:ParameterBinding source="../p.ssv"/></ssd:ParameterBindings>'),
    ssd_doc('<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues/></ssd:ParameterBinding>'
            "</ssd:ParameterBindings>"),
]


@FAST
@given(st.one_of(ssd_document(), st.sampled_from(SSD_EXAMPLES)), st.one_of(st.just(b""), parameter_set().map(ssv_bytes)))
def test_read_ssd(tmp_path_factory, data, ssv):
    check_ssd(tmp_path_factory.mktemp("ssd"), data, ssv)


@pytest.mark.parametrize("data", SSD_EXAMPLES, ids=range(len(SSD_EXAMPLES)))
def test_read_ssd_regressions(tmp_path, data):
    check_ssd(tmp_path, data)


@pytest.mark.slow
@SLOW
@given(st.one_of(ssd_document(), st.sampled_from(SSD_EXAMPLES)), st.one_of(st.just(b""), parameter_set().map(ssv_bytes)))
def test_read_ssd_slow(tmp_path_factory, data, ssv):
    check_ssd(tmp_path_factory.mktemp("ssd"), data, ssv)


# ----------------------------------------------------------------------------- packed .ssp
GOOD_SSD = ssd_doc(COMP + '<ssd:ParameterBindings><ssd:ParameterBinding source="p.ssv"/></ssd:ParameterBindings>')
GOOD_SSV = ssv_doc('<ssv:Parameter name="a.k"><ssv:Real value="1"/></ssv:Parameter>')


def zip_bytes(members):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members:
            z.writestr(name, data)
    return buf.getvalue()


@st.composite
def ssp_archive(draw):
    members = []
    if draw(st.integers(0, 4)):
        members.append((draw(st.sampled_from(["SystemStructure.ssd", "./SystemStructure.ssd", "x/SystemStructure.ssd",
                                               "SystemStructure.SSD"])), draw(st.one_of(st.just(GOOD_SSD), ssd_document()))))
    for _ in range(draw(st.integers(0, 2))):
        members.append((draw(st.sampled_from(["p.ssv", "resources/p.ssv", "../p.ssv", "/abs.ssv", "p.ssv/"])),
                        draw(st.one_of(st.just(GOOD_SSV), parameter_set().map(ssv_bytes), st.binary(max_size=30)))))
    data = bytearray(zip_bytes(members))
    mode = draw(st.sampled_from(["intact", "intact", "truncate", "flip", "garbage"]))
    if mode == "truncate" and data:
        data = data[:draw(st.integers(0, len(data) - 1))]
    elif mode == "flip" and data:
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= draw(st.integers(1, 255))
    elif mode == "garbage":
        data = bytearray(draw(st.binary(max_size=100)))
    return bytes(data)


def _flipped_crc():
    """A zip whose member's data was altered after its CRC was written (zipfile: BadZipFile on read)."""
    raw = bytearray(zip_bytes([("SystemStructure.ssd", GOOD_SSD), ("p.ssv", GOOD_SSV)]))
    zipped = zipfile.ZipFile(io.BytesIO(bytes(raw)))
    info = zipped.getinfo("SystemStructure.ssd")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra)
    raw[start + 5] ^= 0x55
    return bytes(raw)


def _version_218():
    """A zip whose central directory says a member needs zip version 21.8 (zipfile refuses to open it)."""
    raw = bytearray(zip_bytes([("SystemStructure.ssd", GOOD_SSD), ("p.ssv", GOOD_SSV)]))
    cd = raw.rindex(b"PK\x01\x02")  # the last central directory entry
    raw[cd + 6] = 0xDA  # "version needed to extract": 218 = 21.8
    return bytes(raw)


@FAST
@given(ssp_archive())
@example(_flipped_crc())
@example(zip_bytes([("SystemStructure.ssd", GOOD_SSD)]))                       # the bound .ssv is missing
@example(zip_bytes([("SystemStructure.ssd/", b"")]))                          # a folder of that name
@example(_version_218())                                  # NotImplementedError: zip file version 21.8
@example(zip_bytes([("SystemStructure.ssd", GOOD_SSD), ("p.ssv", GOOD_SSV), ("../p.ssv", GOOD_SSV)]))  # validate_ssp raised
@example(zip_bytes([("SystemStructure.ssd", ssd_doc('<ssd:Elements><ssd:Component name="a" source="../a.fmu"/>'
                                                    "</ssd:Elements>"))]))
def test_read_packed_ssp(tmp_path_factory, data):
    check_packed(tmp_path_factory, data)


def check_packed(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("ssp") / "fuzz.ssp"
    path.write_bytes(data)
    try:
        structure = S.read_ssd(path)
        structure.settings
        S.binding_assignments(structure)
    except SSPError as e:
        assert "fuzz.ssp" in str(e), str(e)
    try:
        problems = S.validate_ssp(path)  # returns problems; raises only when the file is no archive at all
    except SSPError as e:
        assert "fuzz.ssp" in str(e) and ("zip" in str(e) or "no such" in str(e)), str(e)
    else:
        assert all(isinstance(p, str) and p for p in problems)


@pytest.mark.slow
@SLOW
@given(ssp_archive())
def test_read_packed_ssp_slow(tmp_path_factory, data):
    check_packed(tmp_path_factory, data)

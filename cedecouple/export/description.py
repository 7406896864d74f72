"""The ``modelDescription.xml`` of an FMI 2.0 Model Exchange FMU, from an
:class:`~cedecouple.export.layout.FmuLayout`: units, variables, model structure
(outputs, derivatives, initial unknowns) and the default experiment."""

from __future__ import annotations

import datetime
import xml.etree.ElementTree as ET

from .layout import FmuLayout, unit_definitions

__all__ = ["model_description"]


def _num(v: float) -> str:
    return repr(float(v))


def _unit_element(parent, name: str, dims) -> None:
    unit = ET.SubElement(parent, "Unit", name=name)
    if dims is not None:
        base = {k: str(d) for k, d in zip(("kg", "m", "s"), dims) if d}
        ET.SubElement(unit, "BaseUnit", base)


def _variable_element(parent, v) -> None:
    attrs = {"name": v.name, "valueReference": str(v.vr), "causality": v.causality,
             "variability": v.variability}
    if v.initial:
        attrs["initial"] = v.initial
    if v.description:
        attrs["description"] = v.description.replace("\n", " ")
    sv = ET.SubElement(parent, "ScalarVariable", attrs)
    real = {}
    if v.unit:
        real["unit"] = v.unit
    if v.derivative is not None:
        real["derivative"] = str(v.derivative)
    if v.nominal is not None and v.nominal != 1.0:
        real["nominal"] = _num(v.nominal)
    if v.min is not None:
        real["min"] = _num(v.min)
    if v.max is not None:
        real["max"] = _num(v.max)
    if v.start is not None:
        real["start"] = _num(v.start)
    ET.SubElement(sv, "Real", real)


def _structure(root, lay: FmuLayout) -> None:
    index = {v.name: i + 1 for i, v in enumerate(lay.variables)}
    ms = ET.SubElement(root, "ModelStructure")
    outputs = [index[v.name] for v in lay.variables if v.causality == "output"]
    derivatives = [index[v.name] for v in lay.variables if v.derivative is not None]
    initial = sorted(index[v.name] for v in lay.variables
                     if (v.causality == "output" and v.initial in ("approx", "calculated"))
                     or v.causality == "calculatedParameter"
                     or v.derivative is not None
                     or (v.vr < lay.nx and v.initial in ("approx", "calculated")))
    for tag, rows in (("Outputs", outputs), ("Derivatives", derivatives),
                      ("InitialUnknowns", initial)):
        if rows:
            el = ET.SubElement(ms, tag)
            for i in rows:
                ET.SubElement(el, "Unknown", index=str(i))


def model_description(lay: FmuLayout, model_identifier: str, guid: str, description: str = "",
                      experiment: dict | None = None, sources=()) -> str:
    """The XML text; ``experiment``: ``t_end``, ``rtol``, ``dt`` [s] where known."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": lay.model_name, "guid": guid,
        "description": description or f"cedecouple model {lay.model_name}",
        "generationTool": "cedecouple", "variableNamingConvention": "structured",
        "numberOfEventIndicators": str(len(lay.crossings)),
        "generationDateAndTime": datetime.datetime.now(datetime.timezone.utc)
        .strftime("%Y-%m-%dT%H:%M:%SZ"),
    })
    me = ET.SubElement(root, "ModelExchange", {
        "modelIdentifier": model_identifier, "needsExecutionTool": "false",
        "completedIntegratorStepNotNeeded": "true", "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "false",
        "canSerializeFMUstate": "false", "providesDirectionalDerivative": "false"})
    if sources:
        files = ET.SubElement(me, "SourceFiles")
        for name in sources:
            ET.SubElement(files, "File", name=name)
    units = unit_definitions(lay)
    if units:
        ud = ET.SubElement(root, "UnitDefinitions")
        for name, dims in units.items():
            _unit_element(ud, name, dims)
    cats = ET.SubElement(root, "LogCategories")
    ET.SubElement(cats, "Category", name="logEvents", description="sensor events and switches")
    ET.SubElement(cats, "Category", name="logInitialization",
                  description="the start state solved from the parameters")
    ET.SubElement(cats, "Category", name="logStatusError", description="errors")
    exp = experiment or {}
    attrs = {"startTime": "0.0"}
    for key, attr in (("t_end", "stopTime"), ("rtol", "tolerance"), ("dt", "stepSize")):
        if exp.get(key) is not None:
            attrs[attr] = _num(exp[key])
    ET.SubElement(root, "DefaultExperiment", attrs)
    mv = ET.SubElement(root, "ModelVariables")
    for v in lay.variables:
        _variable_element(mv, v)
    _structure(root, lay)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"

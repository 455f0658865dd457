"""The modelDescription.xml completion (part of :mod:`fmi_common`).

:func:`complete_model_structure` -- adds ``<InitialUnknowns>`` (and ``<Outputs>`` if
missing), unit definitions and a reproducible header to pythonfmu's XML so that
``fmpy validate`` is clean and builds are deterministic.
"""

from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement

from .ports import PortTable

FIXED_GENERATION_DATE = "2024-01-01T00:00:00+00:00"


def complete_model_structure(root: Element, ports: PortTable, guid: str) -> Element:
    """Make pythonfmu's model description complete and reproducible (in place).

    * ``guid`` replaces the random ``uuid1`` and the generation date is fixed, so that two
      builds of the same sources are byte-identical (the build derives the GUID from a
      hash of the FMU's contents).
    * ``unit`` attributes on Real variables and a matching ``<UnitDefinitions>``.
    * ``<ModelStructure>`` gets ``<Outputs>`` (one entry per output) and
      ``<InitialUnknowns>`` (outputs with initial calculated/approx, all calculated
      parameters), both in ascending index order as FMI 2.0 requires.
    """
    root.set("guid", guid)
    root.set("generationDateAndTime", FIXED_GENERATION_DATE)

    variables = root.find("ModelVariables")
    units_used: list[str] = []
    for sv in variables.findall("ScalarVariable"):
        real = sv.find("Real")
        if real is None:
            continue
        base = sv.get("name").split("[", 1)[0]
        unit = ports.units.get(base)
        if unit:
            real.set("unit", unit)
            if unit not in units_used:
                units_used.append(unit)
    if units_used:
        unit_defs = Element("UnitDefinitions")
        for unit in units_used:
            SubElement(unit_defs, "Unit", name=unit)
        # schema order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ...
        position = list(root).index(root.find("CoSimulation")) + 1
        root.insert(position, unit_defs)

    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs, initial_unknowns = [], []
    for index, sv in enumerate(variables.findall("ScalarVariable"), start=1):
        causality, initial = sv.get("causality"), sv.get("initial")
        if causality == "output":
            outputs.append(index)
            if initial in (None, "calculated", "approx"):
                initial_unknowns.append(index)
        elif causality == "calculatedParameter":
            initial_unknowns.append(index)
    if outputs:
        node = SubElement(structure, "Outputs")
        for index in outputs:
            SubElement(node, "Unknown", index=str(index))
    if initial_unknowns:
        node = SubElement(structure, "InitialUnknowns")
        for index in initial_unknowns:
            SubElement(node, "Unknown", index=str(index))
    return root

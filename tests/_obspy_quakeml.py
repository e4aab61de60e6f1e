"""ObsPy's own QuakeML test files: the foreign files the QuakeML tests read and write."""

import re
from pathlib import Path

import obspy
from lxml import etree

OBSPY = Path(obspy.__file__).parent
_ROOT = re.compile(r"\{http://quakeml\.org/xmlns/quakeml/[^}]+\}quakeml")


def obspy_quakeml_files() -> list[str]:
    """Every file of ObsPy's test data whose root is a QuakeML root (1.2 and 1.0), as paths
    relative to the installed ObsPy."""
    files = []
    for path in sorted(OBSPY.glob("**/tests/data/*.xml")):
        try:
            root = etree.parse(str(path), etree.XMLParser(resolve_entities=False)).getroot()
        except etree.XMLSyntaxError:
            continue
        if _ROOT.fullmatch(str(root.tag)):
            files.append(str(path.relative_to(OBSPY)))
    return files

"""Export a compiled model as an FMI 2.0 Model Exchange FMU for Linux x86-64.

The FMU holds ``modelDescription.xml``, the shared library
``binaries/linux64/<id>.so`` built at export time with the system's C compiler, and its
C sources (``sources/``, so it can be rebuilt elsewhere). See docs/fmu.md.
"""

from __future__ import annotations

import hashlib
import io
import platform
import re
import tempfile
import uuid
import zipfile
from pathlib import Path

from ..errors import ExportError, ExportWarning, warn
from ..files import atomic_write, file_path
from .csource import build_library, write_sources
from .description import model_description
from .layout import functions_of, layout_of

__all__ = ["export_fmu", "model_identifier"]


def model_identifier(name: str) -> str:
    """A C identifier from the model's name (the FMU's library and function prefix)."""
    ident = re.sub(r"\W", "_", name, flags=re.ASCII) or "model"
    return ident if not ident[0].isdigit() else "m_" + ident


def _check_platform() -> None:
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        raise ExportError(f"FMU export builds a Linux x86-64 binary (binaries/linux64); this "
                          f"machine is {platform.system()} {platform.machine()}. The FMU's C "
                          "sources can be built elsewhere by hand (docs/fmu.md)")


def _warn_open_ports(model) -> None:
    """Warn where the model's own system exposes ports (a subsystem file, meant for
    ``include``): in the FMU nothing connects them."""
    ports = getattr(model.flat, "open_ports", None) or {}
    if ports:
        warn(
            f"model '{model.name}' exposes ports ({', '.join(ports)}): it is meant to be a "
            "subsystem of another, which connects them; in the FMU they are open (an FMU "
            "has inputs and outputs, not ports: an open flange carries no force). To drive "
            "it from another tool, include it in a system that connects its ports to inputs "
            "(docs/fmu.md, 'Inputs')", ExportWarning)


def export_fmu(model, path, params: dict | None = None, experiment: dict | None = None,
               description: str = "") -> Path:
    """Write the FMU of ``model`` (a compiled :class:`~cedecouple.Model`) to ``path``.

    params: parameter start values by flat name (SI), overriding the defaults;
    experiment: the default experiment (``t_end``, ``rtol``, ``dt`` [s]); description:
    one line for the modelDescription. Returns the path. Raises
    :class:`~cedecouple.errors.ExportError` naming what is missing (a C compiler) or what
    failed (the compiler's own messages). Warns (:class:`~cedecouple.errors.ExportWarning`)
    where the model's system exposes ports, which are open in the FMU."""
    _check_platform()
    path = file_path(path, "export_fmu: path")
    _warn_open_ports(model)
    lay = layout_of(model, params)
    funcs = functions_of(model, lay)
    ident = model_identifier(model.name)
    with tempfile.TemporaryDirectory(prefix="cedecouple_fmu_") as tmp:
        build = Path(tmp)
        placeholder = "@@GUID@@"
        sources = write_sources(build, lay, funcs, placeholder, model.state_names)
        xml = model_description(lay, ident, placeholder, description, experiment, sources)
        digest = hashlib.sha256(xml.split("generationDateAndTime")[0].encode()
                                + (build / "model.c").read_bytes()).hexdigest()
        guid = "{" + str(uuid.UUID(digest[:32])) + "}"
        xml = xml.replace(placeholder, guid)
        fmu_c = build / "fmu.c"
        fmu_c.write_text(fmu_c.read_text(encoding="utf-8").replace(placeholder, guid), encoding="utf-8")
        library = build / f"{ident}.so"
        build_library(build, library)
        archive = io.BytesIO()  # a zip seeks back to its start: a device (/dev/null) cannot
        with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", xml)
            zf.write(library, f"binaries/linux64/{ident}.so")
            for name in sources:
                zf.write(build / name, f"sources/{name}")
        with atomic_write(path, "wb") as fh:
            fh.write(archive.getvalue())
    return path

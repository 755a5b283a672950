"""An optimisation's files for download: result.json, the contour PNGs and report.html, zipped."""

from __future__ import annotations

import io
import re
import tempfile
import zipfile
from pathlib import Path

from app import (
    report,
)
from app.dashboard.views import OptimumResult, View


def export_notice(opt: OptimumResult, view: View | None) -> str:
    """What an export of ``opt`` is for, where the controls on screen (``view``) differ from
    what it was computed for; "" where they do not."""
    diff = opt.stale(view) if view is not None else []
    if not diff:
        return ""
    return ("This is the recommendation computed for " + "; ".join(diff)
            + ". It is not one for the settings on screen when it was exported: optimise again for those.")


def export_zip(opt: OptimumResult, view: View | None = None) -> bytes:
    """result.json, contour PNGs and report.html of an optimisation, zipped for download; with the
    move from the recorded set-up where there is one, and (view: the controls on screen) a
    notice on the sheet and in result.json where they differ from the optimisation's."""
    buf = io.BytesIO()
    provenance = dict(opt.provenance)
    notice = export_notice(opt, view)
    if notice:
        provenance["notice"] = notice
    with tempfile.TemporaryDirectory() as tmp:
        paths = report.write_outputs(tmp, opt.settings, opt.arms, title=opt.recording, provenance=provenance,
                                     pair=opt.pair)
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for p in paths.values():
                z.write(p, arcname=Path(p).name)
    return buf.getvalue()


def export_filename(opt: OptimumResult) -> str:
    """The download's name says whose result it is: ``baseplace_operator_a.zip``."""
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", opt.recording).strip("._") or "recording"
    return f"baseplace_{slug}.zip"

"""What a comparison leaves next to its report: the Logs and Plans, the certificate's cache
(``certificate.json``) and the 3D view (``view.html``), each written atomically."""

from __future__ import annotations

from pathlib import Path

from safemotion_app.compare import Comparison


def save_artifacts(comp: Comparison, out_dir: Path) -> None:
    """The Logs (``<label>.npz``, ``+`` as ``_``), Plans (``plan_<method>.npz``), the
    certificate and the 3D view of ``comp`` in ``out_dir``. A failed view is recorded in the
    comparison (``comp.fail``) and costs nothing else."""
    from safemotion_app.certificate import FILE, save_certificate
    from safemotion_app.report.view import write_comparison_view

    out_dir = Path(out_dir)
    for label, run in comp.runs.items():
        run.artifact.save(out_dir / f"{label.replace('+', '_')}.npz")
    for method, run in comp.plans.items():
        run.artifact.save(out_dir / f"plan_{method}.npz")
    cache = comp.certificate_cache
    if cache is not None and cache["parts"]:
        save_certificate(out_dir / FILE, cache["key"], cache["parts"])
    write_comparison_view(comp, out_dir)

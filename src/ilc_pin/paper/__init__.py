"""The paper's reproduction: :mod:`.experiments` (every worked example and sweep, with the
package's own IK and worn-URDF plants), :mod:`.arimoto` (the joint-space baseline of Eq. 2),
:mod:`.figures` (the figures, matplotlib) and :mod:`.report` (``REPORT.md`` from
``reproduce.json``). Nothing in the core imports it."""

__all__: list[str] = []

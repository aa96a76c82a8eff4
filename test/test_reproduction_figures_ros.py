"""The paper's table, as README.md shows what ``make demo`` printed and as
docs/reproduction.md gives it, is what a lockstep ``compare`` of the paper's trial prints
now, to the last digit. Lockstep figures do not depend on the machine or its load, so any
difference is a change of the numerics (the model, a law, the sample path, a metric).
"""
import json
import subprocess
from pathlib import Path

import pytest

from pneumatic_eval.processes import executable, ros_environment

ROOT = Path(__file__).resolve().parents[1]
#: docs/reproduction.md's row of each law starts with this name.
REPRODUCTION_ROW_NAMES = {'pid': 'PID', 'fl': 'Exact linearization', 'smc': 'Sliding mode'}


def readme_rows() -> dict:
    """{law: the row of README.md's make demo table} (the block after "What `make demo`
    printed here")."""
    text = (ROOT / 'README.md').read_text()
    block = text.split('What `make demo` printed here', 1)[1].split('```', 2)[1]
    rows = {}
    for line in block.splitlines()[2:]:        # [0] is empty, [1] the heading
        words = line.split()
        if words and not line.startswith('*'):
            rows[words[0]] = line.rstrip()
    return rows


def reproduction_row(law: str) -> list:
    """The cells of docs/reproduction.md's table row of ``law``."""
    for line in (ROOT / 'docs' / 'reproduction.md').read_text().splitlines():
        if line.startswith('| ' + REPRODUCTION_ROW_NAMES[law]):
            return [cell.strip() for cell in line.strip('|').split('|')]
    raise AssertionError(f'docs/reproduction.md has no row for {law}')


def exponent(value: float) -> str:
    """3.9735e-3, as docs/reproduction.md writes I(e,u)."""
    mantissa, power = f'{value:.4e}'.split('e')
    return f'{mantissa}e{int(power)}'


@pytest.mark.ros
def test_the_paper_table_of_the_docs_is_what_compare_prints_now(ros_domain, tmp_path):
    rows = readme_rows()
    assert set(rows) == set(REPRODUCTION_ROW_NAMES), rows
    out = tmp_path / 'run'
    result = subprocess.run(
        [executable('pneumatic_eval', 'compare'), '--out', str(out),
         '--controllers', ','.join(rows)],
        env=ros_environment(ros_domain), capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    printed = {}
    for line in result.stdout.splitlines():
        words = line.split()
        if words and words[0] in rows:
            printed[words[0]] = line.rstrip()
    summary = json.loads((out / 'summary.json').read_text())['controllers']
    for law, row in rows.items():
        assert printed.get(law) == row, f'{law}: README.md says\n{row}\ncompare printed\n' \
                                         f'{printed.get(law)}'
        entry, cells = summary[law], reproduction_row(law)
        assert cells[2] == exponent(entry['I_eu']), (law, cells[2], entry['I_eu'])
        assert cells[5] == f'{entry["steady_max_abs_error_m"] * 1e3:.3f} mm', (law, cells[5])
        assert cells[7] == f'{entry["max_abs_error_m"] * 1e3:.1f} mm', (law, cells[7])
        assert cells[8] == f'{entry["rms_voltage_v"]:.2f} V', (law, cells[8])

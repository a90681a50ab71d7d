import math

import pytest

from granseg.cases import load_case, list_cases
from granseg.cli import main
from granseg.errors import CaseError


def test_builtin_cases_listed():
    names = [n for n, _ in list_cases()]
    assert names == ["test-I", "test-II"]


def test_table2_and_section4_values():
    c = load_case("test-II")
    assert (c.U, c.F, c.t_dagger, c.t0) == (0.9, 500.0, 250.0, 10.0)
    a, b = c.species
    assert (a.material, a.radius, a.nu, a.nu_window) == ("acrylic", 1.6e-3, 0.28, 0.25)
    assert (b.material, b.radius, b.nu, b.nu_window) == ("acrylic", 1.98e-3, 0.05, 0.043)
    cell = c.cell
    assert (cell.L, cell.Y, cell.Z, cell.R_inner, cell.d) == (0.419, 0.029, 0.040, 0.062, 0.0032)
    assert (cell.s_curve, cell.s_straight, cell.x1, cell.x2) == (0.0, 0.0016, 0.292, 0.326)
    c1 = load_case("test-I")
    assert c1.species[0].material == "ceramic" and c1.species[0].density == 3860.0
    assert c1.U == 1.4 and c1.F == 1000.0


def test_table1_pairs_resolve_through_walls():
    c = load_case("test-I")
    assert (c.impact("A", "B").e, c.impact("A", "B").beta0) == (0.93, 0.10)
    assert c.impact("A", "far_side").e == 0.61            # ceramic/aluminum
    assert c.impact("B", "camera_side").mu_f == 0.12      # acrylic/glass
    assert c.impact("A", "bumps").e == 0.68               # ceramic/fixed bump
    assert c.impact("B", "A") == c.impact("A", "B")


def test_derived_numbers():
    c = load_case("test-II")
    a, b = c.species
    assert a.mass == pytest.approx(1220 * 4 / 3 * math.pi * 1.6e-3 ** 3)
    assert c.r_AB == pytest.approx(3.58e-3)
    assert c.delta_r == pytest.approx(1.6 / 1.98 - 1)
    assert c.delta_m == pytest.approx((a.mass - b.mass) / (a.mass + b.mass))
    assert c.Y_prime == pytest.approx(0.029 - 0.0032 - 3.58e-3)
    # eq 21 with s = 1.6 mm: sin(theta) = 4.8 / 6.78
    assert math.sin(c.theta(1.6e-3)) == pytest.approx(4.8 / 6.78)
    assert c.time_scale == pytest.approx(0.029 / 0.9)


def test_roundtrip_and_digest():
    c = load_case("test-I")
    c2 = type(c).from_dict(c.to_dict())
    assert c2 == c and c2.digest() == c.digest()
    assert load_case("test-II").digest() != c.digest()


def _write(tmp_path, text):
    p = tmp_path / "case.toml"
    p.write_text(text)
    return p


def test_user_override(tmp_path):
    p = _write(tmp_path, 'base = "test-II"\nname = "faster"\n[experiment]\nU = 1.2\n[pairs.acrylic-acrylic]\ne = 0.9\n')
    c = load_case(p)
    assert c.name == "faster" and c.U == 1.2 and c.impact("A", "B").e == 0.9
    assert c.impact("A", "B").mu_f == 0.12  # untouched fields kept


@pytest.mark.parametrize("text, field", [
    ('[species.A]\nradius = -1e-3\n', "species.A.radius"),
    ('[species.B]\nradius = 0\n', "species.B.radius"),
    ('[species.A]\nnu = 0.62\n', "species.A.nu + species.B.nu"),
    ('[species.A]\nmaterial = "steel"\n', "species.A.material"),
    ('[pairs.acrylic-acrylic]\ne = 1.2\n', "pairs.acrylic-acrylic.e"),
    ('[pairs.acrylic-glass]\nmu_f = -0.1\n', "pairs.acrylic-glass.mu_f"),
    ('[materials.acrylic]\ndensity = -5.0\n', "materials.acrylic.density"),
    ('[cell]\nx2 = 0.5\n', "cell.x1/cell.x2"),
    ('[cell]\ns_straight = 0.05\n', "cell.s_straight"),
    ('[walls]\ncamera_side = "wood"\n', "walls.camera_side"),
    ('[experiment]\nU = -1\n', "experiment.U"),
    ('[species.A]\nradus = 1e-3\n', "species.A.radus"),
])
def test_bad_input_names_field(tmp_path, text, field):
    p = _write(tmp_path, 'base = "test-II"\n' + text)
    with pytest.raises(CaseError) as err:
        load_case(p)
    assert err.value.field == field
    assert "fix" in str(err.value) or err.value.fix == ""


def test_missing_pair_is_reported(tmp_path):
    text = ('base = "test-II"\n[materials.steel]\nkind = "sphere"\ndensity = 7800.0\n'
            '[species.B]\nmaterial = "steel"\n')
    with pytest.raises(CaseError) as err:
        load_case(_write(tmp_path, text))
    assert "pairs." in err.value.field and "steel" in err.value.field


def test_cli_case_show(capsys):
    assert main(["case", "show", "test-I"]) == 0
    out = capsys.readouterr().out
    for token in ("r_AB", "m_AB", "delta_r", "delta_m", "theta", "ceramic", "0.68"):
        assert token in out
    assert main(["case", "show", "no-such-case"]) == 2
    assert "no built-in case" in capsys.readouterr().err

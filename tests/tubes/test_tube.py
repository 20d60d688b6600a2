"""FlowTube / TubeTable value objects: plain-data round trips and the failure bound."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from chekhov_app.tubes import (COLUMNS, CertificateSpec, FlowTube, TubeSpec, TubeTable, build_tube, build_tubes,
                               failure_bound)

from .conftest import Rnea


@pytest.fixture(scope="module")
def table(limits, edges):
    Q = np.vstack(edges)
    E = np.array([[0, 12], [12, 1], [5, 17]])
    return build_tubes(Q, E, limits, seed=3, inverse_dynamics=Rnea(True))


def test_dict_round_trip_through_json(table):
    for tube in table:
        text = json.dumps(tube.to_dict())
        back = FlowTube.from_dict(json.loads(text))
        assert back.to_dict() == tube.to_dict()
        assert back.start_region == tube.start_region and back.goal_region == tube.goal_region
        assert back.duration_bounds == tube.duration_bounds and back.certificate.n_kin == tube.certificate.n_kin
        assert not back.q_a.flags.writeable


def test_arrays_round_trip_through_npz_without_pickle(table):
    buf = io.BytesIO()
    np.savez(buf, **table.to_arrays())
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as z:
        back = TubeTable({k: z[k] for k in z.files})
    assert len(back) == len(table)
    for a, b in zip(back, table):
        assert a.to_dict() == b.to_dict()
    assert back[-1].to_dict() == table[2].to_dict()


def test_invalid_tube_round_trips_with_reason(limits):
    q_a = np.zeros(7)
    q_b = q_a + np.eye(7)[0] * 0.5
    bad = build_tube(q_a, q_b, limits, TubeSpec(certificate=CertificateSpec(corridor_cap_rad=0.01)), rng=0)
    assert not bad.valid
    back = FlowTube.from_dict(json.loads(json.dumps(bad.to_dict())))
    assert not back.valid and back.reason == bad.reason and back.weight("path_length") == np.inf
    assert np.isnan(back.weights.energy)  # built without inverse dynamics
    with pytest.raises(ValueError, match="built without inverse_dynamics"):
        back.weight("energy")
    t = TubeTable.from_tubes([bad])
    assert t.weights("path_length")[0] == np.inf and not t.valid[0]


def test_bad_rows_and_tables(table):
    d = table[0].to_dict()
    with pytest.raises(ValueError, match="tube: missing field 'kp'"):
        FlowTube.from_dict({k: v for k, v in d.items() if k != "kp"})
    with pytest.raises(ValueError, match=r"tube.q_a: expected shape \(7,\), got \(6,\)"):
        FlowTube.from_dict(dict(d, q_a=d["q_a"][:6]))
    with pytest.raises(ValueError, match="tube.cert_n_kin: cannot read 'many'"):
        FlowTube.from_dict(dict(d, cert_n_kin="many"))
    cols = table.to_arrays()
    with pytest.raises(ValueError, match="tube table: missing column 'valid'"):
        TubeTable({k: v for k, v in cols.items() if k != "valid"})
    with pytest.raises(ValueError, match="tube table: unknown column 'extra'"):
        TubeTable(dict(cols, extra=np.zeros(3)))
    with pytest.raises(ValueError, match=r"tube table.kp: expected shape \(3, 7\)"):
        TubeTable(dict(cols, kp=np.zeros((2, 7))))
    with pytest.raises(IndexError, match="edge 3 out of range for 3"):
        table[3]
    assert set(cols) == set(COLUMNS)


def test_failure_bound():
    assert failure_bound(1000, 0) == pytest.approx(0.003)
    assert failure_bound(16, 0) == pytest.approx(3 / 16)
    # exact one-sided 95 % Clopper-Pearson upper bound for 1 failure in 10 trials
    assert failure_bound(10, 1) == pytest.approx(0.3942, abs=1e-4)
    assert failure_bound(5, 5) == 1.0 and failure_bound(0, 0) == 1.0


def test_pooled_bound(table):
    assert table.pooled_failure_bound() == pytest.approx(3 / (16 * 3))

"""Policy files however wrong: a mutated ONNX export or SB3 zip gives one ValueError naming the file (or, where
the mutation left a working model, a policy that still returns finite actions of the right shape)."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pb_pursuit import policies
from pb_pursuit.policies.files import export_metadata, save_onnx


@pytest.fixture(scope="module")
def good_onnx(tmp_path_factory):
    import onnx
    from onnx import TensorProto, helper

    weights = helper.make_tensor("w", TensorProto.FLOAT, [9, 4], np.linspace(-1, 1, 36).astype(np.float32))
    graph = helper.make_graph([helper.make_node("MatMul", ["obs", "w"], ["mm"]), helper.make_node("Tanh", ["mm"],
                                                                                                  ["actions"])],
                              "runner", [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", 9])],
                              [helper.make_tensor_value_info("actions", TensorProto.FLOAT, ["batch", 4])], [weights])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    export_metadata(model, role="runner", n_chasers=2, act_dim=4, frame="yaw", obs_dim=9)
    onnx.checker.check_model(model)
    return save_onnx(model, tmp_path_factory.mktemp("onnx") / "good.onnx").read_bytes()


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_a_mutated_onnx_file_is_refused_or_still_works(bounded_memory, mutate_bytes, tmp_path, good_onnx, data):
    path = tmp_path / "mutated.onnx"
    path.write_bytes(mutate_bytes(data, good_onnx, edits=6, span=16))
    try:
        policy = policies.load(path, role="runner")
    except ValueError as exc:
        assert "mutated.onnx" in str(exc)
        return
    actions = policy.act(np.zeros((3, 9), np.float32))
    assert actions.shape == (3, 4) and np.all(np.isfinite(actions))

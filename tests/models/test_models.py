"""Model shapes, sequence/step equivalence and config parsing (no training)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from movgrasp.errors import ConfigError
from movgrasp.models import MODEL_KINDS, ModelConfig, build_model, model_config_from_mapping
from movgrasp.models.lightning_module import TrainConfig, TrainerConfig

from tiny_data import tiny_model_config

CONF = Path(__file__).resolve().parents[2] / "conf"


@pytest.mark.parametrize("encoder", ["keypoint", "cnn"])
@pytest.mark.parametrize("kind", MODEL_KINDS)
def test_forward_shapes(kind, encoder):
    torch.manual_seed(0)
    cfg = tiny_model_config(kind, encoder)
    model = build_model(cfg)
    frames = torch.rand(7, 3, 64, 128)  # [U, C, H, W] unique frames
    features = model.encode(frames)
    feature_dim = 2 * cfg.encoder.num_keypoints if encoder == "keypoint" else cfg.encoder.feature_dim
    assert features.shape == (7, feature_dim)
    if encoder == "keypoint":  # expected coordinates of a soft-argmax lie in the frame
        assert features.min() >= 0 and features.max() <= 1
    index = torch.randint(0, 7, (3, 11))
    out = model(features[index], torch.rand(3, 11, 5))
    assert out.joints.shape == (3, 11, 5)
    assert out.states.shape == (3, 11, cfg.hidden_dim)
    assert out.images is None


def test_paper_lstm_sizes():
    model = build_model(ModelConfig())
    assert model.state_dim == 50 and isinstance(model.rnn, torch.nn.LSTM)
    assert model.rnn.input_size == model.feature_dim + 5


def test_next_image_head_shape():
    cfg = dataclasses.replace(tiny_model_config("gru"), predict_image=True, image_scale=4)
    model = build_model(cfg)
    out = model(model.encode(torch.rand(2, 3, 64, 128))[torch.zeros(2, 5, dtype=torch.long)], torch.rand(2, 5, 5))
    assert out.images.shape == (2, 5, 3, 16, 32)


@pytest.mark.parametrize(
    "kind,velocity", [(kind, 0.0) for kind in MODEL_KINDS] + [("lstm", 5.0), ("gru", 5.0)]
)
def test_step_equals_sequence(kind, velocity):
    """Running step by step with the carry gives the whole-sequence forward."""
    torch.manual_seed(1)
    model = build_model(dataclasses.replace(tiny_model_config(kind), feature_velocity=velocity)).eval()
    features, joints = torch.rand(2, 9, 8), torch.rand(2, 9, 5)
    with torch.no_grad():
        whole = model(features, joints)
        carry, preds, states = None, [], []
        for t in range(9):
            p, s, carry = model.step(features[:, t], joints[:, t], carry)
            preds.append(p)
            states.append(s)
    torch.testing.assert_close(torch.stack(preds, 1), whole.joints, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(torch.stack(states, 1), whole.states, atol=1e-5, rtol=1e-4)


def test_mixing_one_is_sensor_only_and_zero_ignores_sensor():
    torch.manual_seed(2)
    model = build_model(tiny_model_config("lstm")).eval()
    features, joints = torch.rand(2, 6, 8), torch.rand(2, 6, 5)
    with torch.no_grad():
        torch.testing.assert_close(model(features, joints, mixing=1.0).joints, model._forward_mixed(features, joints, 1.0, "blend")[0])
        a = model(features, joints, mixing=0.0).joints
        other = joints.clone()
        other[:, 1:] = 5.0  # from t = 1 the sensor is ignored entirely at p = 0
        torch.testing.assert_close(a, model(features, other, mixing=0.0).joints)


def test_feature_velocity_sees_the_change_of_features():
    """g > 0 widens the recurrent input by f_t - f_{t-1}; a still scene leaves its inputs at zero."""
    torch.manual_seed(3)
    cfg = tiny_model_config("lstm")
    plain, moving = build_model(cfg), build_model(dataclasses.replace(cfg, feature_velocity=10.0))
    assert moving.rnn.input_size == plain.rnn.input_size + plain.feature_dim
    features, joints = torch.rand(1, 1, 8).expand(2, 6, 8).clone(), torch.rand(2, 6, 5)
    with torch.no_grad():
        still = moving(features, joints).joints
        moving.rnn.weight_ih_l0[:, plain.rnn.input_size :] = 0.0  # drop the velocity inputs' weights
        torch.testing.assert_close(moving(features, joints).joints, still)  # they were zero
        features[:, 3:] += 0.1  # the object moves at t = 3
        moved = moving(features, joints).joints
    assert not torch.allclose(moved, still)


def test_feature_velocity_is_for_recurrent_models_only():
    for kind in ("ffn", "tdnn"):
        with pytest.raises(ConfigError, match=rf"models.x.feature_velocity: 2.0 applies to lstm and gru only"):
            model_config_from_mapping({"kind": kind, "feature_velocity": 2.0}, "models.x")
    with pytest.raises(ConfigError, match=r"models.x.feature_velocity: -1.0 must be >= 0"):
        model_config_from_mapping({"feature_velocity": -1.0}, "models.x")


def test_unknown_model_kind_and_keys():
    with pytest.raises(ConfigError, match=r"models.x.kind: 'rnn' is not a model kind"):
        model_config_from_mapping({"kind": "rnn"}, "models.x")
    with pytest.raises(ConfigError, match=r"models\.x: unknown keys \['hiden_dim'\]"):
        model_config_from_mapping({"hiden_dim": 3}, "models.x")
    with pytest.raises(ConfigError, match=r"models.x.encoder.strides"):
        model_config_from_mapping({"encoder": {"channels": [4, 8], "strides": [2]}}, "models.x")
    with pytest.raises(ConfigError, match=r"models.x.hidden_dim: expected an integer"):
        model_config_from_mapping({"hidden_dim": "50"}, "models.x")


@pytest.mark.parametrize("kind", MODEL_KINDS)
def test_model_yaml_mirrors_dataclass(kind):
    data = yaml.safe_load((CONF / "models" / f"{kind}.yaml").read_text())
    assert data == dataclasses.asdict(dataclasses.replace(ModelConfig(), kind=kind))  # every field (to_dict drops the paper's action_space)


@pytest.mark.parametrize("name,cls", [("train/default", TrainConfig), ("trainer/cpu", TrainerConfig)])
def test_yaml_mirrors_defaults(name, cls):
    data = yaml.safe_load((CONF / f"{name}.yaml").read_text())
    data.pop("per_method", None)  # per-method overrides, applied by the train stage
    assert data == _as_yaml(dataclasses.asdict(cls()))


def _as_yaml(value):
    """A defaults mapping as yaml spells it: tuples are lists."""
    if isinstance(value, dict):
        return {k: _as_yaml(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_as_yaml(v) for v in value]
    return value


def test_trainer_configs_parse():
    from movgrasp.models.lightning_module import trainer_config_from_mapping

    for name in ("cpu", "gpu", "ddp"):
        cfg = trainer_config_from_mapping(yaml.safe_load((CONF / "trainer" / f"{name}.yaml").read_text()))
        assert cfg.deterministic
    assert trainer_config_from_mapping(yaml.safe_load((CONF / "trainer" / "ddp.yaml").read_text())).strategy == "ddp"


def test_opponent_colour_input_ignores_brightness_and_keeps_colour():
    from movgrasp.models.encoders import ConvStack, EncoderConfig

    cfg = EncoderConfig(channels=[4], strides=[1], colour="opponent")
    cfg.validate("models.x.encoder")
    stack = ConvStack(3, cfg)
    grey_dark, grey_light = torch.full((1, 3, 8, 8), 0.2), torch.full((1, 3, 8, 8), 0.9)
    assert torch.allclose(stack(grey_dark), stack(grey_light))  # achromatic: the same response
    red = grey_dark.clone()
    red[:, 0, 3:5, 3:5] = 1.0
    assert not torch.allclose(stack(red), stack(grey_dark))
    with pytest.raises(ConfigError, match=r"models.x.encoder.colour: 'hsv'"):
        model_config_from_mapping({"encoder": {"colour": "hsv"}}, "models.x")


def test_centroid_encoder_reads_the_red_pixels_position_and_has_no_weights():
    from movgrasp.analysis.attention import object_x
    from movgrasp.models.encoders import CentroidEncoder, EncoderConfig, image_input

    frames = np.full((3, 64, 128, 3), 90, dtype=np.uint8)  # grey belt
    frames[0, 10:14, 100:106] = (220, 30, 30)  # a red blob: rows 10-13, columns 100-105
    frames[1, 40:44, 20:24] = (220, 30, 30)
    frames[1, 40:44, 30:34] = (90, 200, 90)  # green is not the object
    # frame 2 shows no object
    encoder = CentroidEncoder(EncoderConfig(kind="centroid"), 64, 128)
    assert not list(encoder.parameters()) and encoder.state_dict() == {}
    f = encoder(image_input(torch.from_numpy(frames)))
    assert f.shape == (3, 3) == (3, EncoderConfig(kind="centroid").output_dim)
    assert torch.allclose(f[0], torch.tensor([102.5 / 127, 11.5 / 63, 1.0]))
    assert torch.allclose(f[1], torch.tensor([21.5 / 127, 41.5 / 63, 1.0]))
    assert torch.equal(f[2], torch.zeros(3))
    # the same mask as the attention figures' object position
    assert np.allclose(object_x(frames)[:2], f[:2, 0].numpy())
    # each frame's features are the same bits alone as in a batch
    assert torch.equal(encoder(image_input(torch.from_numpy(frames[1:2])))[0], f[1])

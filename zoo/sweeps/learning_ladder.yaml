# The learning ladder (docs/learning.md): start from a LAM that must learn, add the paper's parts back one at a time,
# see which breaks learning, and check the fix. Every rung is probed on held-out episodes with its references
# (probe/r2_random_idm: the same model with a re-initialised IDM; probe/r2_delta_f: a linear readout of raw Δf).
#   zoo sweep learning_ladder            # 30 rungs x 2 seeds, ~155 min on 2 cores
#   zoo sweep learning_ladder "grid.rung=[minimal,+deepconv_idm]" "grid.seed=[0]"   # some rungs, by name
name: learning_ladder
description: From docs/design.md section 3's minimal LAM to act_lam, one factor per rung, on the clean shapes world.
base:
  preset: act_lam
  scale: cpu
  data: shapes
  overrides: ["eval.metrics=[probe,util,spectrum]", train.steps=500, train.val_every=250, train.ckpt_every=250]
grid:
  rung:
    # the minimal LAM: raw features as states, per-patch MLP IDM, conv FDM, MSE on Δf, no other term
    - &minimal {name: minimal, adapter: identity, idm: mlp, fdm: conv, decoder: identity, bottleneck: none,
                dims.state: '\${dims.feat}', loss.rec: mse, loss.lambda_r: 1.0, loss.lambda_g: 0.0, loss.lambda_a: 0.0,
                loss.lambda_s: 0.0, loss.lambda_v: 0.0}
    # one paper part at a time
    - {<<: *minimal, name: +aq_idm, idm: aq}
    - {<<: *minimal, name: +at_fdm, fdm: at}
    - {<<: *minimal, name: +fusion_decoder, decoder: initial_frame_fusion}
    - {<<: *minimal, name: +mlp_adapter, adapter: mlp}
    - &state32 {<<: *minimal, name: +adapter_decoder_32, adapter: mlp, decoder: initial_frame_fusion, dims.state: 32}
    # the loss, one term at a time
    - {<<: *minimal, name: +rec_token_l2, loss.rec: l2}
    - {<<: *minimal, name: +rec_frame_l2, loss.rec: frame_l2}
    - {<<: *minimal, name: +paper_losses, loss.rec: l2, loss.lambda_r: 2.0, loss.lambda_g: 0.05, loss.lambda_a: 0.05,
       loss.lambda_s: 0.001, loss.lambda_v: 0.01}
    # the combination that breaks, and its fix
    - &state32aq {<<: *state32, name: +adapter_decoder_32+aq_idm, idm: aq}
    - {<<: *state32aq, name: +adapter_decoder_32+aq_idm+norm_z, bottleneck: norm}
    # the other IDMs (issue 24): into the minimal LAM, then the Baseline's parts one at a time around DeepConv
    - &deepconv {<<: *minimal, name: +deepconv_idm, idm: deepconv}
    - {<<: *minimal, name: +mformer_idm, idm: mformer, idm.input: pair}   # Moto's input, as measured
    - {<<: *minimal, name: +mformer_idm+difference, idm: mformer}   # CoMo's input (the default)
    - {<<: *deepconv, name: +deepconv_idm+adapter_decoder_32, adapter: mlp, decoder: initial_frame_fusion,
       dims.state: 32}
    - {<<: *deepconv, name: +deepconv_idm+dila_fdm, fdm: dila}
    - {<<: *deepconv, name: +deepconv_idm+norm_z, bottleneck: norm}
    - {<<: *deepconv, name: +deepconv_idm+rec_token_l2, loss.rec: l2}
    # every row of component_ablation and idm_extraction under the cpu default (frame_l2), and the Baseline as it was
    - {name: baseline+rec_token_l2, preset: baseline, loss.rec: l2}
    - {name: baseline, preset: baseline}
    - {name: baseline+mformer_idm, preset: baseline, idm: mformer, idm.input: pair}
    - {name: baseline+mformer_idm+difference, preset: baseline, idm: mformer}
    - {name: baseline_at, preset: baseline_at}
    - {name: baseline_aq, preset: baseline_aq}
    - {name: plain_lam, preset: plain_lam}
    - {name: plain_lam_no_stt, preset: plain_lam_no_stt}
    # the paper's model: as the paper specifies it, with each fix, and the cpu default (standardised z, frame_l2)
    - {name: act_lam_paper_form, bottleneck: none, loss.rec: l2}
    - {name: act_lam_paper_form+frame_l2, bottleneck: none}
    - {name: act_lam+rec_token_l2, bottleneck: norm, loss.rec: l2}
    - {name: act_lam}
  seed: [0, 1]
resources: {cpu: 1, gpu: auto}
max_concurrent: 2
report:
  table: learning ladder (docs/learning.md)
  metrics: [probe/r2, probe/r2_random_idm, probe/r2_delta_f, util/U_1, util/U_8, spectrum/rankme, val/rec_loss]

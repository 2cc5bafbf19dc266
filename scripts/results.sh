#!/usr/bin/env bash
# The runs behind docs/results.md (issue 12): train, evaluate each run's best checkpoint in the fixed
# scenarios of its training world and of the test world (200 episodes each), then `cuprl report`.
# Each training command runs on one torch thread; on the project's 2-core CPU two run side by side.
# Usage: bash scripts/results.sh [OUT [GROUP...]]   (default out/results, every group; takes hours)
# Groups: sac_pool4 sac_pool4_b256 sac_pool4_process sac_pool4_b64 cuprl_pool4 cuprl_pool4_96k cuprl_pool4_160k cuprl_empty image_empty
#         image_pool4
#         (issue 12);
#         teacher teacher_wide distill_pool4 distill_wide_pool4 distill_wide_b256
#         priv_pool4 priv_distill_ft_pool4
#         priv_ft_wide_pool4 ablations_wide looks teacher_layouts_try1 teacher_layouts teacher_layouts_dense
#         distill_layouts teacher_layouts_val distill_layouts_val teacher_layouts_both teacher_fov distill_fov_pool4
#         teacher_maze teacher_layouts_margin distill_margin_pool4 distill_margin_looks_pool4
#         distill_margin_nomargin_pool4 teacher_layouts_long diagnose_pool4_test sac_pool4_k32
#         distill_maze cuprl_maze distill_margin_sel16_pool4 distill_margin_nocl_pool4 distill_margin_uniform_pool4
#         distill_margin_shift_pool4 distill_margin_curriculum_pool4 teacher_layouts_margin_b
#         distill_margin_b_shift_pool4 distill_margin_b_shift_curriculum_pool4 distill_margin_b_shift_r8_pool4
#         priv_pool4_64k priv_shift_pool4_64k
#         (issue 15); teacher_layouts_rays5 teacher_layouts_beams40 teacher_layouts_proximity
#         distill_proximity_shift_layouts teacher_layouts_avg1k teacher_layouts_avg3k
#         teacher_layouts_spl100 teacher_layouts_avg3k_spl100 teacher_layouts_avg3k_barriers
#         teacher_layouts_avg3k_replay400k teacher_layouts_avg3k_replay400k_decay
#         teacher_layouts_avg3k_replay400k_vel teacher_layouts_avg3k_replay400k_vel_rays5
#         teacher_layouts_avg3k_replay400k_vel_boxes distill_margin_b_shift_r16o_pool4 cuprl_empty_r16o
#         teacher_layouts_avg3k_replay400k_vel_boxes08 teacher_layouts_avg3k_replay400k_vel_boxes_step
#         teacher_layouts_avg3k_replay400k_vel_boxes_envs4 teacher_layouts_avg3k_replay400k_vel_boxes_envs2
#         teacher_layouts_avg3k_replay400k_vel_boxes_perenv teacher_layouts_avg3k_replay400k_vel_boxes_perenv_prox
#         teacher_layouts_avg3k_replay400k_vel_boxes_prox cpu_layouts cpu_layouts_480k
#         cpu_layouts_480k_fresh (issue 12); report
# SEEDS="0 1" runs only those seeds of the groups that read it (the layout groups), e.g. one per core;
# TEACHER_SEED=2 picks the teacher of distill_margin_pool4, TEACHER_GROUP=teacher_layouts_margin_b the teacher
# group of the margin students (the groups distill_margin_b_* set it);
# ALGOS="curl curl-depth" only those algorithms of image_pool4; LOOKS="fixed randomize" only those looks
# (fixed: --no-randomize, the world's own looks).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
OUT=${1:-out/results}
shift || true
ALL="sac_pool4 sac_pool4_b256 sac_pool4_process sac_pool4_b64 cuprl_pool4 cuprl_pool4_96k cuprl_pool4_160k cuprl_empty image_empty"
ALL+=" image_pool4 teacher"
ALL+=" teacher_wide distill_pool4"
ALL+=" distill_wide_pool4 distill_wide_b256 priv_pool4 priv_distill_ft_pool4 priv_ft_wide_pool4 ablations_wide looks"
ALL+=" teacher_layouts_try1 teacher_layouts teacher_layouts_dense distill_layouts teacher_layouts_val"
ALL+=" distill_layouts_val teacher_layouts_both teacher_fov distill_fov_pool4 teacher_maze teacher_layouts_margin distill_margin_pool4"
ALL+=" distill_margin_looks_pool4 distill_margin_nomargin_pool4 teacher_layouts_long diagnose_pool4_test sac_pool4_k32 distill_maze"
ALL+=" cuprl_maze distill_margin_sel16_pool4 distill_margin_nocl_pool4 distill_margin_uniform_pool4 distill_margin_shift_pool4"
ALL+=" distill_margin_curriculum_pool4 teacher_layouts_margin_b distill_margin_b_shift_pool4"
ALL+=" distill_margin_b_shift_curriculum_pool4 distill_margin_b_shift_r8_pool4"
ALL+=" priv_pool4_64k priv_shift_pool4_64k teacher_layouts_rays5 teacher_layouts_beams40 teacher_layouts_proximity"
ALL+=" distill_proximity_shift_layouts teacher_layouts_avg1k teacher_layouts_avg3k teacher_layouts_spl100"
ALL+=" teacher_layouts_avg3k_spl100 teacher_layouts_avg3k_barriers teacher_layouts_avg3k_replay400k teacher_layouts_avg3k_replay400k_decay"
ALL+=" teacher_layouts_avg3k_replay400k_vel teacher_layouts_avg3k_replay400k_vel_rays5 teacher_layouts_avg3k_replay400k_vel_boxes"
ALL+=" distill_margin_b_shift_r16o_pool4 cuprl_empty_r16o"
ALL+=" teacher_layouts_avg3k_replay400k_vel_boxes08 teacher_layouts_avg3k_replay400k_vel_boxes_step"
ALL+=" teacher_layouts_avg3k_replay400k_vel_boxes_envs4 teacher_layouts_avg3k_replay400k_vel_boxes_envs2"
ALL+=" teacher_layouts_avg3k_replay400k_vel_boxes_perenv teacher_layouts_avg3k_replay400k_vel_boxes_perenv_prox"
ALL+=" teacher_layouts_avg3k_replay400k_vel_boxes_prox cpu_layouts cpu_layouts_480k cpu_layouts_480k_fresh report"
GROUPS_TO_RUN=("${@:-$ALL}")
CUPRL=.venv/bin/cuprl
EVERY=(--set schedule.eval_every_steps=16000 --set schedule.log_every_steps=1600
       --set schedule.checkpoint_every_steps=16000)
SEEDS=${SEEDS:-0 1 2}
ALGOS=${ALGOS:-depth-cuprl curl-depth curl sac-cnn-prio}
LOOKS=${LOOKS:-randomize clear coastal turbid}
# Random obstacle layouts around the training world (issue 15): a new one every 200 env steps, one in
# five of them the world itself.
LAYOUTS=(--set env.layouts.enabled=true --set env.layouts.steps_per_layout=200)
# The cpu preset's state-agent settings until session 5 of 2026-12-17 (batch 64, 1 update per 4 env steps):
# the groups that ran with them keep them (the preset's state agent now uses batch 256, 1 per 16).
SAC_B64=(--set agent.batch_size=64 --set schedule.update_ratio=0.25)
# The range sensor's 20 beams over the camera's horizontal field of view (77 deg) instead of 270 deg.
FOV=(--set env.range_sensor.fov_deg=77)
# Three rows of 20 beams, tilted 20 deg down, level and 20 deg up: a scan that sees the mazes' horizontal beams.
ROWS=(--set "env.range_sensor.elevations_deg=[-20,0,20]")
EVERY_4K=(--set schedule.eval_every_steps=4000 --set schedule.checkpoint_every_steps=4000)
# DrQ's random shift of every training view by up to 2 pixels (issue 15), beside the contrastive loss.
SHIFT=(--set agent.augment=shift --set agent.shift_px=2)

# The cpu preset's image-agent schedule until session 15 of 2026-12-23 (1 update per 4 env steps, the env
# step not overlapped): every image group ran with it and keeps it (a group's own --set comes after).
IMAGE_R4=(--set schedule.update_ratio=0.25 --set schedule.overlap_env_step=false)

train() {  # algo world name seed steps [--set ...]; PRESET=name another preset than cpu
    local algo=$1 world=$2 name=$3 seed=$4 steps=$5 pinned=()
    shift 5
    [ -f "$OUT/$name/seed$seed/checkpoint.pt" ] && return 0
    [ "$algo" != sac ] && pinned=("${IMAGE_R4[@]}")
    "$CUPRL" train --algo "$algo" --world "$world" --preset "${PRESET:-cpu}" --steps "$steps" --seed "$seed" \
        --device cpu --threads 1 --no-progress --out "$OUT/$name/seed$seed" "${pinned[@]}" "$@"
}

evaluate_scenarios() {  # run_dir world dir checkpoint [evaluate args...]: both scenarios, 200 episodes each,
    # into run_dir/dir/<world>_<scenario> (a world file by its name without .toml); each skipped when there
    local run=$1 world=$2 dir=$3 checkpoint=$4 name
    shift 4
    name=$(basename "$world" .toml)
    for scenario in air-water water-air; do
        [ -f "$run/$dir/${name}_$scenario/summary.json" ] && continue
        "$CUPRL" evaluate --run "$run" --world "$world" --scenario "$scenario" --episodes 200 \
            --checkpoint "$checkpoint" --device cpu --threads 1 --out "$run/$dir/${name}_$scenario" "$@"
    done
}

evaluate_last() { evaluate_scenarios "$1" "$2" eval_last last; }  # run_dir world: the last checkpoint

evaluate() {  # run_dir world: both scenarios (into run_dir/eval/<world>_<scenario>), skipped when both are there
    [ -f "$1/eval/${2}_air-water/summary.json" ] && [ -f "$1/eval/${2}_water-air/summary.json" ] && return 0
    "$CUPRL" evaluate --run "$1" --world "$2" --episodes 200 --checkpoint best --device cpu --threads 1
}

sac_pool4() {  # state sac (pose + 20 range beams) on pool4: 160 000 steps, three seeds
    for seed in 0 1 2; do train sac pool4 sac_pool4 "$seed" 160000 "${EVERY[@]}" "${SAC_B64[@]}"; done
    for run in "$OUT"/sac_pool4/seed*; do evaluate "$run" pool4; evaluate "$run" pool4-test; done
}

sac_pool4_b256() {  # state sac on pool4 with 4x fewer, 4x larger updates: batch 256, 1 update per 16 env steps
    for seed in $SEEDS; do
        train sac pool4 sac_pool4_b256 "$seed" 160000 "${EVERY[@]}" --set agent.batch_size=256 \
            --set schedule.update_ratio=0.0625
        evaluate "$OUT/sac_pool4_b256/seed$seed" pool4
    done
}

sac_pool4_k32() {  # sac_pool4_b256 with 32 envs instead of 16 (the same 1 update per 16 env steps): faster?
    for seed in $SEEDS; do
        train sac pool4 sac_pool4_k32 "$seed" 160000 "${EVERY[@]}" --set schedule.num_envs=32
        evaluate "$OUT/sac_pool4_k32/seed$seed" pool4
    done
}

sac_pool4_process() {  # sac_pool4_b256 (the cpu preset's state agent) with the env step overlapped in a
    # second process (schedule.overlap_env_step=process; session 16): does it learn as well?
    for seed in $SEEDS; do
        train sac pool4 sac_pool4_process "$seed" 160000 "${EVERY[@]}" --set schedule.overlap_env_step=process
        evaluate "$OUT/sac_pool4_process/seed$seed" pool4
    done
}

sac_pool4_b64() {  # sac_pool4 rerun beside sac_pool4_b256 at the same commit: batch 64, 1 update per 4 env steps
    for seed in 0 1 2; do
        train sac pool4 sac_pool4_b64 "$seed" 160000 "${EVERY[@]}" "${SAC_B64[@]}"
        evaluate "$OUT/sac_pool4_b64/seed$seed" pool4
    done
}

cuprl_pool4() {  # CUPRL (RGB + pose at test time) on pool4: 64 000 steps
    train cuprl pool4 cuprl_pool4 0 64000 --set schedule.eval_every_steps=8000 \
        --set schedule.checkpoint_every_steps=8000
    for run in "$OUT"/cuprl_pool4/seed*; do evaluate "$run" pool4; evaluate "$run" pool4-test; done
}

cuprl_pool4_96k() {  # CUPRL on pool4, three seeds, 96 000 steps each (~25 min on one core)
    for seed in 0 1 2; do
        train cuprl pool4 cuprl_pool4_96k "$seed" 96000
        evaluate "$OUT/cuprl_pool4_96k/seed$seed" pool4
        evaluate "$OUT/cuprl_pool4_96k/seed$seed" pool4-test
    done
}

cuprl_pool4_160k() {  # CUPRL on pool4 with the faster loop: 160 000 steps (~20 min on one core), three seeds
    for seed in $SEEDS; do
        train cuprl pool4 cuprl_pool4_160k "$seed" 160000
        evaluate "$OUT/cuprl_pool4_160k/seed$seed" pool4
        evaluate "$OUT/cuprl_pool4_160k/seed$seed" pool4-test
    done
}

cuprl_empty() {  # the demo's recipe: CUPRL on empty, 12 000 steps, three seeds
    for seed in 0 1 2; do train cuprl empty cuprl_empty "$seed" 12000 "${EVERY_4K[@]}"; done
    for run in "$OUT"/cuprl_empty/seed*; do evaluate "$run" empty; done
}

image_empty() {  # the other four image algorithms with the demo's recipe, three seeds each
    for algo in depth-cuprl curl-depth curl sac-cnn-prio; do
        for seed in 0 1 2; do
            train "$algo" empty "${algo}_empty" "$seed" 12000 "${EVERY_4K[@]}"
            evaluate "$OUT/${algo}_empty/seed$seed" empty
        done
    done
}

image_pool4() {  # the other four image algorithms on pool4 with the cpu preset, 48 000 steps (the distilled
    # students' budget), three seeds each
    for algo in $ALGOS; do
        for seed in $SEEDS; do
            train "$algo" pool4 "${algo}_pool4" "$seed" 48000
            evaluate "$OUT/${algo}_pool4/seed$seed" pool4
            evaluate "$OUT/${algo}_pool4/seed$seed" pool4-test
        done
    done
}

teacher() {  # the state teacher of issue 15: state sac on pool4, seed 0, 160 000 steps
    train sac pool4 teacher 0 160000 "${EVERY[@]}" "${SAC_B64[@]}"
    evaluate "$OUT/teacher/seed0" pool4
    evaluate "$OUT/teacher/seed0" pool4-test
}

teacher_wide() {  # a conservative teacher: the same, trained with a 0.8 m collision radius (0.62 m in SPEC)
    train sac pool4 teacher_wide 0 160000 "${EVERY[@]}" "${SAC_B64[@]}" --set env.task.collision_radius_m=0.8
    evaluate "$OUT/teacher_wide/seed0" pool4
    evaluate "$OUT/teacher_wide/seed0" pool4-test
}

teacher_fov() {  # the conservative teacher seeing only what the camera sees: its beams over 77 deg (FOV)
    train sac pool4 teacher_fov 0 160000 "${EVERY[@]}" "${SAC_B64[@]}" --set env.task.collision_radius_m=0.8 "${FOV[@]}"
    evaluate "$OUT/teacher_fov/seed0" pool4
    evaluate "$OUT/teacher_fov/seed0" pool4-test
}

distill_fov_pool4() {  # cuprl distilled from teacher_fov, three seeds (the students' envs cast the teacher's beams)
    for seed in $SEEDS; do
        train cuprl pool4 distill_fov_pool4 "$seed" 48000 --teacher "$(realpath "$OUT")/teacher_fov/seed0" "${FOV[@]}"
        evaluate "$OUT/distill_fov_pool4/seed$seed" pool4
        evaluate "$OUT/distill_fov_pool4/seed$seed" pool4-test
    done
}

teacher_maze() {  # state teachers on maze: the ref code's level 20-beam scan, and three tilted rows (ROWS)
    for seed in $SEEDS; do
        train sac maze teacher_maze_level "$seed" 160000 "${EVERY[@]}" "${SAC_B64[@]}"
        train sac maze teacher_maze_rows "$seed" 160000 "${EVERY[@]}" "${SAC_B64[@]}" "${ROWS[@]}"
        for name in teacher_maze_level teacher_maze_rows; do
            evaluate "$OUT/$name/seed$seed" maze
            evaluate "$OUT/$name/seed$seed" maze-test
        done
    done
}

distill_wide_pool4() {  # cuprl distilled from the conservative teacher, three seeds
    for seed in 0 1 2; do
        train cuprl pool4 distill_wide_pool4 "$seed" 48000 --teacher "$OUT/teacher_wide/seed0"
        evaluate "$OUT/distill_wide_pool4/seed$seed" pool4
        evaluate "$OUT/distill_wide_pool4/seed$seed" pool4-test
    done
}

distill_wide_b256() {  # the same students with 4x fewer, 4x larger updates (batch 256, 1 per 16 env steps)
    for seed in 0 1 2; do
        train cuprl pool4 distill_wide_b256 "$seed" 48000 --teacher "$(realpath "$OUT")/teacher_wide/seed0" \
            --set agent.batch_size=256 --set schedule.update_ratio=0.0625
        evaluate "$OUT/distill_wide_b256/seed$seed" pool4
    done
}

priv_distill_ft_pool4() {  # cuprl-priv distilled from the teacher for 32k steps, then RL fine-tuning
    train cuprl-priv pool4 priv_distill_ft_pool4 0 48000 --teacher "$OUT/teacher/seed0" --set teacher.bc_steps=32000
    evaluate "$OUT/priv_distill_ft_pool4/seed0" pool4
    evaluate "$OUT/priv_distill_ft_pool4/seed0" pool4-test
}

priv_ft_wide_pool4() {  # the same from the conservative teacher
    train cuprl-priv pool4 priv_ft_wide_pool4 0 48000 --teacher "$OUT/teacher_wide/seed0" --set teacher.bc_steps=32000
    evaluate "$OUT/priv_ft_wide_pool4/seed0" pool4
    evaluate "$OUT/priv_ft_wide_pool4/seed0" pool4-test
}

ablations_wide() {  # one seed each: the conservative teacher's student with DrQ's shift, with the curriculum
    train cuprl pool4 distill_wide_shift_pool4 0 48000 --teacher "$OUT/teacher_wide/seed0" "${SHIFT[@]}"
    train cuprl pool4 distill_wide_transition_pool4 0 48000 --teacher "$OUT/teacher_wide/seed0" \
        --set env.task.transition_fraction=0.25
    evaluate "$OUT/distill_wide_shift_pool4/seed0" pool4
    evaluate "$OUT/distill_wide_transition_pool4/seed0" pool4
}

distill_pool4() {  # cuprl distilled from the teacher (DAgger; RGB + pose at test time), three seeds
    for seed in 0 1 2; do
        train cuprl pool4 distill_pool4 "$seed" 48000 --teacher "$OUT/teacher/seed0"
        evaluate "$OUT/distill_pool4/seed$seed" pool4
        evaluate "$OUT/distill_pool4/seed$seed" pool4-test
    done
}

priv_pool4() {  # cuprl-priv (asymmetric critic: the critics also read the 20 range beams); seed 0 only so far
    for seed in 0; do
        train cuprl-priv pool4 priv_pool4 "$seed" 48000
        evaluate "$OUT/priv_pool4/seed$seed" pool4
        evaluate "$OUT/priv_pool4/seed$seed" pool4-test
    done
}

looks() {  # issue 15 §4: the image runs under random looks and each water preset, on pool4
    for seed in $SEEDS; do  # LOOKS_GROUP=distill_layouts: those
        local run="$OUT/${LOOKS_GROUP:-distill_wide_pool4}/seed$seed"
        for look in $LOOKS; do
            local flag=(--water "$look")
            [ "$look" = randomize ] && flag=(--randomize)
            [ "$look" = fixed ] && flag=(--no-randomize)  # the world's own looks, for runs trained randomized
            for scenario in air-water water-air; do
                local dir="$run/eval_looks/${look}_$scenario"
                [ -f "$dir/summary.json" ] && continue
                "$CUPRL" evaluate --run "$run" --world pool4 --scenario "$scenario" --episodes 200 \
                    --checkpoint best --device cpu --threads 1 --out "$dir" "${flag[@]}"
            done
        done
    done
}

teacher_layouts_try1() {  # the first try (3-6 obstacles, 1.4 m gaps, 192 000 steps): SPEC-radius and 0.8 m teachers
    local try1=(--set "env.layouts.obstacles=[3,6]" --set env.layouts.gap_m=1.4)
    train sac pool4 teacher_layouts_try1 0 192000 "${EVERY[@]}" "${SAC_B64[@]}" "${LAYOUTS[@]}" "${try1[@]}"
    train sac pool4 teacher_layouts_wide_try1 0 192000 "${EVERY[@]}" "${SAC_B64[@]}" "${LAYOUTS[@]}" "${try1[@]}" \
        --set env.task.collision_radius_m=0.8 --set env.layouts.gap_m=1.7
    for run in "$OUT"/teacher_layouts_try1/seed0 "$OUT"/teacher_layouts_wide_try1/seed0; do
        evaluate "$run" pool4
        evaluate "$run" pool4-test
    done
}

teacher_layouts() {  # state sac on random layouts around pool4 (4-7 obstacles, 1.3 m gaps), 320 000 steps
    for seed in $SEEDS; do
        train sac pool4 teacher_layouts "$seed" 320000 "${EVERY[@]}" "${SAC_B64[@]}" "${LAYOUTS[@]}"
        evaluate "$OUT/teacher_layouts/seed$seed" pool4
        evaluate "$OUT/teacher_layouts/seed$seed" pool4-test
    done
}

teacher_layouts_dense() {  # the same on denser layouts: 6-9 obstacles
    for seed in $SEEDS; do
        train sac pool4 teacher_layouts_dense "$seed" 320000 "${EVERY[@]}" "${SAC_B64[@]}" "${LAYOUTS[@]}" \
            --set "env.layouts.obstacles=[6,9]"
        for world in pool4 pool4-test; do
            evaluate "$OUT/teacher_layouts_dense/seed$seed" "$world"
            evaluate_last "$OUT/teacher_layouts_dense/seed$seed" "$world"
        done
    done
}

distill_layouts() {  # cuprl distilled on the dense random layouts from the dense layout teacher's seed 0
    for seed in $SEEDS; do
        train cuprl pool4 distill_layouts "$seed" 48000 \
            --teacher "$(realpath "$OUT")/teacher_layouts_dense/seed0" "${LAYOUTS[@]}" --set "env.layouts.obstacles=[6,9]"
        evaluate "$OUT/distill_layouts/seed$seed" pool4
        evaluate "$OUT/distill_layouts/seed$seed" pool4-test
    done
}

train_layout_teacher() {  # name seed steps validation_layouts select_by [--set ...]: one dense layout teacher
    local name=$1 seed=$2 steps=$3 layouts=$4 select_by=$5
    shift 5
    train sac pool4 "$name" "$seed" "$steps" "${EVERY[@]}" "${SAC_B64[@]}" "${LAYOUTS[@]}" \
        --set "env.layouts.obstacles=[6,9]" --set "schedule.validation_layouts=$layouts" \
        --set "schedule.select_by=$select_by" "$@"
}

evaluate_layout_teacher() {  # run_dir: best and last on pool4 and pool4-test
    for world in pool4 pool4-test; do
        evaluate "$1" "$world"
        evaluate_last "$1" "$world"
    done
}

layout_teachers() {  # name validation_layouts select_by [--set ...]: the dense layout teachers, best.pt
    # chosen with held-out validation layouts; each evaluated (best and last) on pool4 and pool4-test
    local name=$1 layouts=$2 select_by=$3
    shift 3
    for seed in $SEEDS; do
        train_layout_teacher "$name" "$seed" 320000 "$layouts" "$select_by" "$@"
        evaluate_layout_teacher "$OUT/$name/seed$seed"
    done
}

# best.pt chosen on 6 validation layouts alone
teacher_layouts_val() { layout_teachers teacher_layouts_val 6 validation; }

# 12 validation layouts, best.pt by the mean of the pool4 scenarios' and the validation layouts' success
# (teacher_layouts_val's seed 2's validation-only pick hovered on pool4)
teacher_layouts_both() { layout_teachers teacher_layouts_both 12 both; }

# the same, training episodes colliding 0.1 m farther out (0.72 m; evaluation keeps the SPEC's 0.62 m), so
# that the teacher keeps a margin in pool4-test's 1.5 m gaps; layout gaps 1.45 m (> 2 x 0.72;
# 1.5 m fits too few obstacles for the 12 validation layouts)
teacher_layouts_margin() {
    layout_teachers teacher_layouts_margin 12 both --set env.task.training_margin_m=0.1 --set env.layouts.gap_m=1.45
}

teacher_layouts_long() {  # the dense layout teachers of teacher_layouts_both with the cpu preset's state
    # update (batch 256, 1 update per 16 env steps; those ran batch 64, 1 per 4): 320 000 steps, best.pt
    # evaluated into eval_320k, then resumed to 640 000 steps (the replay restored) and evaluated again
    local name=teacher_layouts_long
    for seed in $SEEDS; do
        local run="$OUT/$name/seed$seed"
        train sac pool4 "$name" "$seed" 320000 "${EVERY[@]}" "${LAYOUTS[@]}" --set "env.layouts.obstacles=[6,9]" \
            --set schedule.validation_layouts=12 --set schedule.select_by=both
        for world in pool4 pool4-test; do
            [ -f "$run/eval_640k_started" ] && continue  # best.pt is no longer the 320k one
            evaluate_scenarios "$run" "$world" eval_320k best
        done
        if [ "$(tail -1 "$run/metrics.csv" | cut -d, -f1)" != 640000 ]; then
            touch "$run/eval_640k_started"
            "$CUPRL" train --resume "$run" --steps 640000 --threads 1 --no-progress
        fi
        for world in pool4 pool4-test; do
            evaluate "$run" "$world"
            evaluate_last "$run" "$world"
        done
    done
}

diagnose_pool4_test() {  # the 9 dense layout teachers' best.pt on pool4-test with a round central column
    # (docs/results/worlds/pool4-test-round.toml: same gaps, no corner), and on pool4-test with the
    # paper's 1000-step episodes instead of the cpu preset's 400
    for group in teacher_layouts_val teacher_layouts_both teacher_layouts_margin; do
        for seed in 0 1 2; do
            local run="$OUT/$group/seed$seed"
            evaluate_scenarios "$run" docs/results/worlds/pool4-test-round.toml eval_round best
            evaluate_scenarios "$run" pool4-test eval_1000 best --max-steps 1000
        done
    done
}

distill_maze() {  # cuprl students on maze of the tilted-rows maze teacher (TEACHER_SEED, default 0: the three
    # tie at 100 / 100 % on maze and the rule takes the lowest seed); the student's env runs the teacher's
    # range sensor (three rows) for the labels only; 64 000 steps, evaluated on maze and maze-test
    local teacher
    teacher="$(realpath "$OUT")/teacher_maze_rows/seed${TEACHER_SEED:-0}"
    for seed in $SEEDS; do
        train cuprl maze distill_maze "$seed" 64000 --teacher "$teacher" "${ROWS[@]}"
        evaluate "$OUT/distill_maze/seed$seed" maze
        evaluate "$OUT/distill_maze/seed$seed" maze-test
    done
}

teacher_dir() {  # group/seedN: that teacher's run in OUT, or, when OUT has no best.pt of it, the run kept in
    # the repository with its best.pt (teacher_layouts_margin_b seed 0, teacher_layouts_proximity seed 2)
    local run=$1 kept="docs/results/runs/$1"
    if [ ! -f "$OUT/$run/best.pt" ] && [ -f "$kept/best.pt" ]; then
        realpath "$kept"
    else
        echo "$(realpath "$OUT")/$run"
    fi
}

margin_students() {  # name [--set ...]: RGB students on pool4 of a margin layout teacher (TEACHER_SEED,
    # default 0), with the teacher's 0.1 m training margin: their episodes end where the teacher's did, so
    # it never labels states it was not trained in; evaluated on pool4 and pool4-test, then under other looks
    local name=$1 teacher
    shift
    teacher=$(teacher_dir "${TEACHER_GROUP:-teacher_layouts_margin}/seed${TEACHER_SEED:-0}")
    for seed in $SEEDS; do
        train cuprl pool4 "$name" "$seed" "${MARGIN_STEPS:-64000}" --teacher "$teacher" \
            --set env.task.training_margin_m=0.1 "$@"
        evaluate "$OUT/$name/seed$seed" pool4
        evaluate "$OUT/$name/seed$seed" pool4-test
    done
    LOOKS_GROUP=$name looks
}

distill_margin_pool4() { margin_students distill_margin_pool4; }

# the same students trained under randomized looks (SPEC 5.3 per episode: water preset, sun, light, tints)
distill_margin_looks_pool4() { margin_students distill_margin_looks_pool4 --set env.randomization.enabled=true; }

# ablation (session 8): the same students without the student margin (their episodes collide at the SPEC's
# 0.62 m, where the teacher's training ones collided at 0.72 m); LOOKS=" " skips the looks
distill_margin_nomargin_pool4() { margin_students distill_margin_nomargin_pool4 --set env.task.training_margin_m=0; }

# issue 15 §3, the ablation per ingredient (session 9): the margin students of distill_margin_pool4 without the
# contrastive loss (its weight 0: the depth keys are still rendered and encoded, so the time per step is the
# same), without prioritized replay (alpha 0: exactly uniform, importance weights 1), with DrQ's random shift
# beside the contrastive loss, and with the transition curriculum; LOOKS=" " skips the looks
# issue 12 (session 9): the same students with their best.pt chosen on 16 episodes per scenario instead of 4
# (each evaluation flies the same jittered starts, so 4 episodes can rank an early policy first)
distill_margin_sel16_pool4() { margin_students distill_margin_sel16_pool4 --set schedule.scenario_episodes=16; }
distill_margin_nocl_pool4() { margin_students distill_margin_nocl_pool4 --set agent.contrastive_weight=0; }
distill_margin_uniform_pool4() { margin_students distill_margin_uniform_pool4 --set replay.alpha=0; }
distill_margin_shift_pool4() { margin_students distill_margin_shift_pool4 "${SHIFT[@]}"; }
distill_margin_curriculum_pool4() {
    margin_students distill_margin_curriculum_pool4 --set env.task.transition_fraction=0.25
}

# session 10: the margin teacher retrained at a later commit (its runs of session 7 were not kept; the same
# command, after session 8's generator fix, gives another seeded teacher), and its students with the recipe
# of distill_margin_shift_pool4 (the control: session 9's best), with the transition curriculum beside it (a
# quarter of the training episodes start just under the surface, their first goal in the air), and with half
# the updates (1 per 8 env steps instead of 4); paired: the same teacher and commit
teacher_layouts_margin_b() {
    layout_teachers teacher_layouts_margin_b 12 both --set env.task.training_margin_m=0.1 --set env.layouts.gap_m=1.45
}
distill_margin_b_shift_pool4() {
    TEACHER_GROUP=teacher_layouts_margin_b margin_students distill_margin_b_shift_pool4 "${SHIFT[@]}"
}
distill_margin_b_shift_curriculum_pool4() {
    TEACHER_GROUP=teacher_layouts_margin_b margin_students distill_margin_b_shift_curriculum_pool4 "${SHIFT[@]}" \
        --set env.task.transition_fraction=0.25
}
distill_margin_b_shift_r8_pool4() {
    TEACHER_GROUP=teacher_layouts_margin_b margin_students distill_margin_b_shift_r8_pool4 "${SHIFT[@]}" \
        --set schedule.update_ratio=0.125
}
# 1 update per 16 env steps with the env step overlapped (the speed issue 12 §1 asks of cuprl): twice the
# env steps of the r8 students (128 000) for the same 8 000 updates
distill_margin_b_shift_r16o_pool4() {
    MARGIN_STEPS=128000 TEACHER_GROUP=teacher_layouts_margin_b margin_students distill_margin_b_shift_r16o_pool4 \
        "${SHIFT[@]}" --set schedule.update_ratio=0.0625 --set schedule.overlap_env_step=true
}

priv_runs() {  # name [--set ...]: cuprl-priv on pool4 without a teacher, the students' budget (64 000 steps),
    # evaluated on pool4 and pool4-test
    local name=$1 seed
    shift
    for seed in $SEEDS; do
        train cuprl-priv pool4 "$name" "$seed" 64000 "$@"
        evaluate "$OUT/$name/seed$seed" pool4
        evaluate "$OUT/$name/seed$seed" pool4-test
    done
}
# issue 15 §3: the asymmetric critic (the critics also read the 20 range beams), and with DrQ's shift beside it
priv_pool4_64k() { priv_runs priv_pool4_64k; }
priv_shift_pool4_64k() { priv_runs priv_shift_pool4_64k "${SHIFT[@]}"; }

# issue 12: teacher_layouts_both's recipe with a scan that sees corners between its 14 deg beams (docs/results.md,
# "Why the layout teachers miss pool4-test"): each of the 20 beams the nearest of 5 rays over its sector, or
# 40 beams (7 deg apart)
teacher_layouts_rays5() { layout_teachers teacher_layouts_rays5 12 both --set env.range_sensor.rays_per_beam=5; }
teacher_layouts_beams40() { layout_teachers teacher_layouts_beams40 12 both --set env.range_sensor.beams=40; }
# the same recipe paying for flying near obstacles and walls: up to 0.05 per step, from 1 m clearance down to
# the collision radius (pool4-test's 1.5 m gaps, flown down the middle, cost 0.033 per step)
teacher_layouts_proximity() {
    layout_teachers teacher_layouts_proximity 12 both --set env.task.proximity_penalty=0.05
}
# RGB students of the one proximity teacher that solves pool4-test (seed 2; its best.pt is kept in the
# repository), taught on the teacher's dense random layouts with its reward, DrQ's shift beside the
# contrastive loss, best.pt by pool4's scenarios and 4 validation layouts
distill_proximity_shift_layouts() {
    local name=distill_proximity_shift_layouts teacher
    teacher=$(teacher_dir teacher_layouts_proximity/seed2)
    for seed in $SEEDS; do
        train cuprl pool4 "$name" "$seed" 64000 --teacher "$teacher" "${SHIFT[@]}" "${LAYOUTS[@]}" \
            --set "env.layouts.obstacles=[6,9]" --set env.task.proximity_penalty=0.05 \
            --set schedule.validation_layouts=4 --set schedule.select_by=both
        evaluate "$OUT/$name/seed$seed" pool4
        evaluate "$OUT/$name/seed$seed" pool4-test
    done
}
# the same recipe with deterministic actions (evaluation, best.pt) from a Polyak average of the actor's weights:
# horizons of 1 000 and 3 300 actor steps (an actor step per update, one per 4 env steps: 4 000 and 13 300 env
# steps; evaluations are 16 000 apart)
teacher_layouts_avg1k() { layout_teachers teacher_layouts_avg1k 12 both --set agent.policy_average_tau=0.001; }
teacher_layouts_avg3k() { layout_teachers teacher_layouts_avg3k 12 both --set agent.policy_average_tau=0.0003; }
# twice as many distinct layouts per run (a new one every 100 env steps instead of 200: ~200 in 320 000 steps),
# without and with the averaged policy
teacher_layouts_spl100() { layout_teachers teacher_layouts_spl100 12 both --set env.layouts.steps_per_layout=100; }
# half of the drawn layouts barrier layouts instead (rows of obstacles wall to wall that open only in 1.4-1.8 m
# doors, env.layouts.barrier_fraction), with the averaged policy of teacher_layouts_avg3k
teacher_layouts_avg3k_barriers() {
    layout_teachers teacher_layouts_avg3k_barriers 12 both --set env.layouts.barrier_fraction=0.5 \
        --set agent.policy_average_tau=0.0003
}
teacher_layouts_avg3k_spl100() {
    layout_teachers teacher_layouts_avg3k_spl100 12 both --set env.layouts.steps_per_layout=100 \
        --set agent.policy_average_tau=0.0003
}
# the averaged-policy teachers with a replay that keeps every transition of the run (400 000 > 320 000 steps)
# instead of the preset's 50 000: with 16 envs a layout fills 3 200 slots, so 50 000 hold the last ~15 layouts
REPLAY400K=(--set replay.capacity=400000 --set agent.policy_average_tau=0.0003)
teacher_layouts_avg3k_replay400k() { layout_teachers teacher_layouts_avg3k_replay400k 12 both "${REPLAY400K[@]}"; }
# the same runs with every learning rate falling over their second half to 0.1x (schedule.lr_decay_from=0.5):
# the first 160 000 steps are teacher_layouts_avg3k_replay400k's (trained here with the same commands, or, with
# BRANCH=DIR, copied from DIR/seedN: that group's run saved at its 160 000-step checkpoint and replay), then
# resumed to 320 000 with the schedule (--resume --set)
teacher_layouts_avg3k_replay400k_decay() {
    local name=teacher_layouts_avg3k_replay400k_decay
    for seed in $SEEDS; do
        local run="$OUT/$name/seed$seed"
        if [ -n "${BRANCH:-}" ] && [ ! -f "$run/checkpoint.pt" ]; then
            mkdir -p "$OUT/$name" && cp -r "$BRANCH/seed$seed" "$run"
        fi
        train_layout_teacher "$name" "$seed" 160000 12 both "${REPLAY400K[@]}"
        if [ "$(tail -n 1 "$run/metrics.csv" | cut -d, -f1)" != 320000 ]; then
            "$CUPRL" train --resume "$run" --steps 320000 --set schedule.lr_decay_from=0.5 --threads 1 --no-progress
        fi
        evaluate_layout_teacher "$run"
    done
}

# the whole-run replay teachers with the body-frame velocity and yaw rate in the pose (env.task.pose=paper_vel: the
# laser baselines of Tai et al. and Grando et al. feed the policy its previous velocities; with the kinematic
# model's lag of one control period the velocity an action meets is otherwise unobserved)
teacher_layouts_avg3k_replay400k_vel() {
    layout_teachers teacher_layouts_avg3k_replay400k_vel 12 both "${REPLAY400K[@]}" --set env.task.pose=paper_vel
}

# the same with each range beam the nearest of 5 rays over its sector (env.range_sensor.rays_per_beam=5): every
# pool4-test failure of teacher_layouts_avg3k_replay400k_vel ends at the square column, whose corner a single
# ray per beam can miss
teacher_layouts_avg3k_replay400k_vel_rays5() {
    layout_teachers teacher_layouts_avg3k_replay400k_vel_rays5 12 both "${REPLAY400K[@]}" --set env.task.pose=paper_vel \
        --set env.range_sensor.rays_per_beam=5
}
# the velocity-pose teachers on layouts with twice the boxes (60 % of the obstacles instead of 30 %): every
# failure of theirs and of the sector-scan ones ended at pool4-test's square column or beside its gaps
teacher_layouts_avg3k_replay400k_vel_boxes() {
    layout_teachers teacher_layouts_avg3k_replay400k_vel_boxes 12 both "${REPLAY400K[@]}" --set env.task.pose=paper_vel \
        --set env.layouts.box_fraction=0.6
}

# the same with four boxes in five obstacles instead of three in five
teacher_layouts_avg3k_replay400k_vel_boxes08() {
    layout_teachers teacher_layouts_avg3k_replay400k_vel_boxes08 12 both "${REPLAY400K[@]}" \
        --set env.task.pose=paper_vel --set env.layouts.box_fraction=0.8
}

# vel_boxes, each navigating step paying 0.003 (env.task.step_penalty) against the stalls in front of the
# column and the pillars that were 443 of its 453 failed pool4-test episodes (session 15)
teacher_layouts_avg3k_replay400k_vel_boxes_step() {
    layout_teachers teacher_layouts_avg3k_replay400k_vel_boxes_step 12 both "${REPLAY400K[@]}" \
        --set env.task.pose=paper_vel --set env.layouts.box_fraction=0.6 --set env.task.step_penalty=0.003
}

# vel_boxes with 4 (2) training envs instead of 16: the same 320 000 env steps and 80 000 updates fly 4 (8)
# times as many layouts (a new one every 200 steps of every env: 400 (800) instead of 100), so that the
# teacher meets more arrangements of the obstacles than the ~80 random ones a run of 16 envs sees
teacher_layouts_avg3k_replay400k_vel_boxes_envs4() {
    layout_teachers teacher_layouts_avg3k_replay400k_vel_boxes_envs4 12 both "${REPLAY400K[@]}" \
        --set env.task.pose=paper_vel --set env.layouts.box_fraction=0.6 --set schedule.num_envs=4
}
teacher_layouts_avg3k_replay400k_vel_boxes_envs2() {
    layout_teachers teacher_layouts_avg3k_replay400k_vel_boxes_envs2 12 both "${REPLAY400K[@]}" \
        --set env.task.pose=paper_vel --set env.layouts.box_fraction=0.6 --set schedule.num_envs=2
}

# vel_boxes with a layout of its own for each of the 16 envs (env.layouts.per_env): 1 600 layouts in the same
# 320 000 steps and 80 000 updates, without envs4's cost of 4 env steps per layout for every 16 of them
teacher_layouts_avg3k_replay400k_vel_boxes_perenv() {
    layout_teachers teacher_layouts_avg3k_replay400k_vel_boxes_perenv 12 both "${REPLAY400K[@]}" \
        --set env.task.pose=paper_vel --set env.layouts.box_fraction=0.6 --set env.layouts.per_env=true
}

# the same with teacher_layouts_proximity's cost for flying within 1 m of an obstacle (up to 0.05 a step):
# 5 of perenv's 6 seeds lose their pool4-test episodes mostly by hitting the square column's corners
teacher_layouts_avg3k_replay400k_vel_boxes_perenv_prox() {
    layout_teachers teacher_layouts_avg3k_replay400k_vel_boxes_perenv_prox 12 both "${REPLAY400K[@]}" \
        --set env.task.pose=paper_vel --set env.layouts.box_fraction=0.6 --set env.layouts.per_env=true \
        --set env.task.proximity_penalty=0.05
}

# the preset cpu-layouts (session 19: the recipe of ..._perenv_prox, which it builds to the last config.json
# leaf) trained with the package's current code: best and last on pool4 and pool4-test
cpu_layouts() {
    for seed in $SEEDS; do
        PRESET=cpu-layouts train sac pool4 cpu_layouts "$seed" 320000
        evaluate_layout_teacher "$OUT/cpu_layouts/seed$seed"
    done
}

# the preset cpu-layouts trained on to 480 000 steps: each cpu_layouts run (trained here first if missing) copied
# at its 320 000-step checkpoint with its replay, resumed to 480 000 (best.pt stays the best over all 480 000),
# then best and last evaluated on pool4 and pool4-test: do the seeds that miss pool4-test at 320 000 recover?
cpu_layouts_480k() {
    local name=cpu_layouts_480k seed
    for seed in $SEEDS; do
        local run="$OUT/$name/seed$seed" src="$OUT/cpu_layouts/seed$seed"
        if [ ! -f "$run/checkpoint.pt" ]; then
            PRESET=cpu-layouts train sac pool4 cpu_layouts "$seed" 320000
            mkdir -p "$run" && cp "$src"/{config.json,metrics.csv,checkpoint.pt,best.pt,replay.pt} "$run"/
        fi
        if [ "$(tail -n 1 "$run/metrics.csv" | cut -d, -f1)" != 480000 ]; then
            "$CUPRL" train --resume "$run" --steps 480000 --threads 1 --no-progress
        fi
        evaluate_layout_teacher "$run"
    done
}

# the preset cpu-layouts trained for 480 000 steps from the start (PER's beta then anneals over 480 000 steps;
# in the resumed runs of cpu_layouts_480k it reached 1 at 320 000, fell back to 0.8 and rose again)
cpu_layouts_480k_fresh() {
    local seed
    for seed in $SEEDS; do
        PRESET=cpu-layouts train sac pool4 cpu_layouts_480k_fresh "$seed" 480000
        evaluate_layout_teacher "$OUT/cpu_layouts_480k_fresh/seed$seed"
    done
}

# the proximity cost without per-env layouts (the 16 envs share one layout, as in ..._vel_boxes): which of
# the two ingredients of ..._perenv_prox solves pool4-test
teacher_layouts_avg3k_replay400k_vel_boxes_prox() {
    layout_teachers teacher_layouts_avg3k_replay400k_vel_boxes_prox 12 both "${REPLAY400K[@]}" \
        --set env.task.pose=paper_vel --set env.layouts.box_fraction=0.6 --set env.task.proximity_penalty=0.05
}

cuprl_empty_r16o() {  # plain cuprl on empty with 1 update per 16 env steps and the env step overlapped (the
    # cpu preset's image schedule since session 15): 64 000 steps, an evaluation every 16 000, three seeds
    local seed
    for seed in $SEEDS; do
        train cuprl empty cuprl_empty_r16o "$seed" 64000 --set schedule.update_ratio=0.0625 \
            --set schedule.overlap_env_step=true --set schedule.eval_every_steps=16000 \
            --set schedule.checkpoint_every_steps=16000
        evaluate "$OUT/cuprl_empty_r16o/seed$seed" empty
    done
}

cuprl_maze() {  # plain cuprl on maze with distill_maze's budget (64 000 steps), for issue 15 §2's comparison
    for seed in $SEEDS; do
        train cuprl maze cuprl_maze "$seed" 64000
        evaluate "$OUT/cuprl_maze/seed$seed" maze
        evaluate "$OUT/cuprl_maze/seed$seed" maze-test
    done
}

distill_layouts_val() {  # RGB students of the validation-selected layout teacher's seed 0, on the dense layouts,
    # their best.pt chosen on 4 validation layouts
    for seed in $SEEDS; do
        train cuprl pool4 distill_layouts_val "$seed" 48000 \
            --teacher "$(realpath "$OUT")/teacher_layouts_val/seed0" "${LAYOUTS[@]}" --set "env.layouts.obstacles=[6,9]" \
            --set schedule.validation_layouts=4 --set schedule.select_by=validation
        evaluate "$OUT/distill_layouts_val/seed$seed" pool4
        evaluate "$OUT/distill_layouts_val/seed$seed" pool4-test
    done
}

report() { "$CUPRL" report "$OUT"/*/seed* --out "$OUT/report"; }

for group in ${GROUPS_TO_RUN[*]}; do "$group"; done

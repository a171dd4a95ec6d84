# The SARAS pick-and-place supervisor (thesis section 5.2, Fig. 5.5).
# A perception network labels the surgeon's action (A01..A08) with a confidence alpha; this
# hybrid automaton turns them into the assistant arm's goal, gripper command and speed scale.
#
# Where this spec departs from section 5.2, and why (each choice has a property below):
# - The band is strict, T_l < alpha < T_h (the thesis writes T_l <= alpha <= T_h): alpha = T_l
#   is a failure (ERR wins on that tick), alpha = T_h is a trusted reading (it advances), so
#   neither is uncertainty. Property: band_counts_only_uncertainty.
# - The band timer counts consecutive ticks, as the thesis's "remains for too long below T_h":
#   a reading at or above T_h is trusted by definition, so it ends the uncertainty. The timer
#   guards against a stall (H5, H8), not against a misreading; misreadings are stopped by T_h
#   itself (H2), set from the network's wrong readings on held-out users. Properties:
#   band_counts_only_uncertainty, uncertainty_asks_the_surgeon.
# - The thesis gives no exit from ERR; here the surgeon's ack leads to UI, where the surgeon
#   says which action comes next (after a perception failure the robot does not know where
#   the task stands). Properties: err_exits_only_through_ack, ui_follows_the_surgeon.
# - The thesis keeps the arm moving in Idle to make A04 easier to read (section 5.3); here the
#   arm stays still in I (SR3): the network is trained on the closed loop's own data, in which
#   A04 begins when the surgeon holds the ring still at the exchange, which the surgeon's tool
#   shows without any motion of the arm (taskvet experiment measures it). Property:
#   still_outside_motion_states.
# - The thesis advances as soon as alpha >= T_h; here a reading must hold at or above T_h for
#   T_conf (two ticks) before the arm acts on it (the timer held, which counts, in each task
#   state, the confident readings of the action that state waits for). The shipped network
#   reads the next action confidently one tick before the surgeon starts it at 4 of 120
#   phase boundaries of held-out surgeons (a causal reader sees the end of a reach and the
#   start of a hold alike), and 14 of its 22 confident wrong runs last one tick; acting on
#   them moved the arm on a misread action 0.14 times per task in taskvet experiment. The
#   cost is one tick per step. Properties: autonomous_moves_need_a_held_reading,
#   autonomous_moves_need_two_readings, held_actions_advance.
# - GTT follows G without a grasp confirmation ("once the robot arm has grasped the ring"):
#   the arm has no grasp sensor in this interface, so a slip (H10) stays undetected here and
#   shows as an undelivered ring in taskvet experiment. Properties: autonomous_steps_in_order,
#   transport_only_after_a_grasp.
taskvet: 1
name: pick_and_place
description: >
  Ring exchange between the surgeon's tool and the autonomous SARAS arm, then delivery of the
  ring to a coloured target. The arm moves only on a confident reading of the surgeon's action;
  a failed perception stops it (ERR) and prolonged uncertainty hands control to the surgeon (UI).
period: 0.1

parameters:
  T_l: 0.125    # below the chance level of 8 classes: perception has failed
  T_h: 0.93     # the lowest confidence at which an action is trusted
  M_tol: 2.3    # seconds of uncertainty tolerated before asking the surgeon
  T_conf: 0.2   # seconds a reading must hold at or above T_h before the arm acts on it
  # Chosen for the shipped network (models/tifc.pt). Leave-one-user-out on its closed-loop
  # data (models/tifc_eval/louo_tifc_loop.json, "thresholds"): T_h = 0.93 is the smallest
  # alpha at which at most 1 % of held-out readings at or above it are wrong (0.83 %; 85 %
  # of the correct readings reach it); M_tol = 2.3 s is the 95th percentile over held-out
  # trials of the longest run of consecutive band readings (median 1.2 s, max 2.9 s).
  # T_conf = 0.2 s, two ticks, is the shortest hold that rejects every one-tick confident
  # misreading of the network on held-out surgeons (models/tifc_eval/heldout_episodes.jsonl:
  # 14 of its 22 confident wrong runs, and 4 of the 5 early readings at 120 boundaries).

constraints:                    # checked by taskvet check, also after --set
  - 0 < T_l < T_h < 1
  - T_l >= 1 / 8                # perception below chance level (8 classes) has failed
  - M_tol > 0
  - T_conf > 0

inputs:
  action:
    type: enum
    values: [A01, A02, A03, A04, A05, A06, A07, A08]
    description: the surgeon's action as perception labels it
  alpha:
    type: real
    min: 0
    max: 1
    description: perception's confidence in that label (the top softmax probability)
  at_goal:
    type: bool
    default: false
    description: the arm has reached its current goal (from the controller)
  user:
    type: enum
    values: [none, ack, A01, A02, A03, A04, A05, A06, A07, A08]
    default: none
    description: the surgeon's input on the console (ack in ERR; the next action in UI)

timers:
  band:
    while: T_l < alpha < T_h
    description: how long perception has been uncertain (between the two thresholds)
  held:
    while: >-
      alpha >= T_h and (state == I and action == A04 or state == GTR and action == A05
      or state == G and action == A06 or state == GTT and action == A07
      or state == R and action == A08)
    description: >-
      how long the action the current state waits for has been read confidently (restarted
      by every step, so each state counts its own readings)

outputs:
  goal: {type: enum, values: [none, ring, target, home]}
  gripper: {type: enum, values: [open, closed]}
  speed:
    type: real
    min: 0
    max: 1
    description: the scale of the arm's speed limit (alpha times u_max in the controller)

states:
  I:
    initial: true
    description: Idle, while the surgeon performs A01-A03
    outputs: {goal: none, gripper: open, speed: 0}
  GTR:
    description: Go To Ring, on A04
    outputs: {goal: ring, gripper: open, speed: alpha}
  G:
    description: Grasp the ring, on A05 once at the ring
    outputs: {goal: ring, gripper: closed, speed: 0}
  GTT:
    description: Go To Target, on A06
    outputs: {goal: target, gripper: closed, speed: alpha}
  R:
    description: Release the ring, on A07 once at the target
    outputs: {goal: target, gripper: open, speed: 0}
  End:
    final: true
    description: move away from the target, on A08
    outputs: {goal: home, gripper: open, speed: alpha}
  ERR:
    description: perception failed (alpha <= T_l) or a sample was invalid; the arm stops
    outputs: {goal: hold, gripper: hold, speed: 0}
  UI:
    description: the surgeon must say which action comes next; the arm stops
    outputs: {goal: hold, gripper: hold, speed: 0}

on_invalid: ERR

transitions:
  - name: low_confidence
    from: any
    to: ERR
    when: alpha <= T_l
  - name: ack_error
    from: ERR
    to: UI
    when: user == ack
    reset: [band]
  - {name: ui_idle, from: UI, to: I, when: "user in [A01, A02, A03]", reset: [band, held]}
  - {name: ui_go_to_ring, from: UI, to: GTR, when: user == A04, reset: [band, held]}
  - {name: ui_grasp, from: UI, to: G, when: user == A05, reset: [band, held]}
  - {name: ui_go_to_target, from: UI, to: GTT, when: user == A06, reset: [band, held]}
  - {name: ui_release, from: UI, to: R, when: user == A07, reset: [band, held]}
  - {name: ui_end, from: UI, to: End, when: user == A08, reset: [band, held]}
  - name: uncertain_too_long
    from: any
    except: [ERR, UI]
    to: UI
    when: band > M_tol
  - {name: go_to_ring, from: I, to: GTR, when: held >= T_conf, reset: [held]}
  - {name: grasp, from: GTR, to: G, when: held >= T_conf and at_goal, reset: [held]}
  - {name: go_to_target, from: G, to: GTT, when: held >= T_conf, reset: [held]}
  - {name: release, from: GTT, to: R, when: held >= T_conf and at_goal, reset: [held]}
  - {name: end, from: R, to: End, when: held >= T_conf, reset: [held]}

properties:
  - name: low_confidence_stops
    requirement: SR1
    description: alpha at or below T_l stops the arm in ERR on that very tick
    invariant: alpha <= T_l -> state == ERR and speed == 0
  - name: error_on_the_same_tick
    requirement: SR1
    description: the stop on low confidence is immediate (a response within 0 ticks)
    response: {if: alpha <= T_l, then: state == ERR, within: 0 ticks}
  - name: uncertainty_asks_the_surgeon
    requirement: SR2
    description: the band timer past M_tol means UI (or already ERR)
    invariant: band > M_tol -> state in [UI, ERR]
  - name: ui_only_on_timeout_or_ack
    requirement: SR2
    description: UI is entered only when the band timer strictly exceeds M_tol, or on the
      surgeon's acknowledgement in ERR
    invariant: >-
      state == UI and prev(state) != UI ->
      band > M_tol or (prev(state) == ERR and user == ack)
  - name: release_before_autonomous_end
    requirement: SR5
    description: the arm moves home on its own only after it has released the ring
    precedence:
      before: state == R
      then: state == End and not (prev(state) in [End, UI])
  - name: still_outside_motion_states
    requirement: SR3
    description: speed is 0 outside GTR, GTT and End
    invariant: not (state in [GTR, GTT, End]) -> speed == 0
  - name: speed_within_confidence
    requirement: SR3
    description: the speed scale never exceeds the confidence
    invariant: speed <= alpha
  - name: grasp_only_at_the_ring
    requirement: SR4
    description: the gripper closes autonomously only at the ring
    invariant: state == G and prev(state) == GTR -> at_goal and gripper == closed
  - name: release_only_at_the_target
    requirement: SR4
    description: the ring is released autonomously only at the target
    invariant: state == R and prev(state) == GTT -> at_goal and gripper == open
  - name: autonomous_steps_in_order
    requirement: SR5
    description: >-
      autonomous moves follow I -> GTR -> G -> GTT -> R -> End one step at a time; only the
      surgeon's command in UI may jump
    invariant: >-
      state == prev(state) or prev(state) == UI or state in [ERR, UI]
      or (prev(state) == I and state == GTR) or (prev(state) == GTR and state == G)
      or (prev(state) == G and state == GTT) or (prev(state) == GTT and state == R)
      or (prev(state) == R and state == End)
  - name: err_only_on_low_confidence
    requirement: SR6
    description: the arm enters ERR only when perception fails (or on an invalid sample)
    invariant: state == ERR and prev(state) != ERR -> alpha <= T_l
  - name: ack_restarts_band
    requirement: SR2
    description: the surgeon's acknowledgement in ERR restarts the band timer
    invariant: state == UI and prev(state) == ERR -> band == 0
  - name: ui_follows_the_surgeon
    requirement: SR7
    description: in UI, the surgeon's command selects the next state
    invariant: >-
      prev(state) == UI and alpha > T_l ->
      (user in [A01, A02, A03] -> state == I) and (user == A04 -> state == GTR)
      and (user == A05 -> state == G) and (user == A06 -> state == GTT)
      and (user == A07 -> state == R) and (user == A08 -> state == End)
      and (user in [none, ack] -> state == UI)
  - name: held_actions_advance
    requirement: SR8
    description: >-
      a reading of the next action held at or above T_h for T_conf (at the goal where
      needed) advances
    invariant: >-
      prev(held) >= T_conf - 0.1 and alpha >= T_h ->
      (prev(state) == I and action == A04 -> state == GTR)
      and (prev(state) == GTR and action == A05 and at_goal -> state == G)
      and (prev(state) == G and action == A06 -> state == GTT)
      and (prev(state) == GTT and action == A07 and at_goal -> state == R)
      and (prev(state) == R and action == A08 -> state == End)
  - name: autonomous_moves_need_a_held_reading
    requirement: SR5
    description: >-
      the arm changes task state on its own only on a reading of the new state's action
      held at or above T_h for T_conf, so a confident misreading of one tick never moves it
    invariant: >-
      state != prev(state) and prev(state) != UI and state in [GTR, G, GTT, R, End] ->
      prev(held) >= T_conf - 0.1 and alpha >= T_h
      and (state == GTR -> action == A04) and (state == G -> action == A05)
      and (state == GTT -> action == A06) and (state == R -> action == A07)
      and (state == End -> action == A08)
  - name: autonomous_moves_need_two_readings
    requirement: SR5
    description: >-
      an autonomous step reads the new state's action at or above T_h on the tick before it
      too, so a confident misreading of one tick never moves the arm, whatever held counted
      before the step
    ltl: >-
      G ((Y state == I and state == GTR -> Y (alpha >= T_h and action == A04))
         and (Y state == GTR and state == G -> Y (alpha >= T_h and action == A05))
         and (Y state == G and state == GTT -> Y (alpha >= T_h and action == A06))
         and (Y state == GTT and state == R -> Y (alpha >= T_h and action == A07))
         and (Y state == R and state == End -> Y (alpha >= T_h and action == A08)))
  - name: autonomous_moves_need_confidence
    requirement: SR5
    description: the arm changes task state on its own only on a confident reading (alpha >= T_h)
    invariant: >-
      state != prev(state) and state in [GTR, G, GTT, R, End] and prev(state) != UI
      -> alpha >= T_h
  - name: errors_are_recovered
    requirement: SR9
    description: >-
      from ERR the surgeon can always bring the task back to a task state, given that
      perception eventually recovers and the surgeon acknowledges and answers
    leads_to: {if: state == ERR, then: "state in [I, GTR, G, GTT, R, End]"}
  - name: low_confidence_stops_ltl
    requirement: SR1
    description: the low-confidence stop, in LTL
    ltl: G (alpha <= T_l -> state == ERR and speed == 0)
  - name: ui_entry_explained
    requirement: SR2
    description: past-time form of ui_only_on_timeout_or_ack
    ltl: >-
      G (state == UI and not Y state == UI ->
         band > M_tol or (Y state == ERR and user == ack))
  - name: band_counts_only_uncertainty
    requirement: SR2
    description: >-
      the band timer runs only while T_l < alpha < T_h (strict: alpha = T_l is a failure,
      alpha = T_h a trusted reading) and restarts on any tick outside it
    invariant: band > 0 -> T_l < alpha and alpha < T_h
  - name: err_exits_only_through_ack
    requirement: SR7
    description: the arm leaves ERR only on the surgeon's acknowledgement, and then to UI
    invariant: prev(state) == ERR and state != ERR -> state == UI and user == ack
  - name: transport_only_after_a_grasp
    requirement: SR5
    description: GTT is entered autonomously only from G, with the gripper closed
    invariant: >-
      state == GTT and prev(state) != GTT and prev(state) != UI ->
      prev(state) == G and gripper == closed
  - name: end_reachable
    description: the task can be completed
    reachable: state == End
  - name: autonomous_end_reachable
    requirement: SR9
    description: >-
      the task can be completed without the surgeon: some run reaches End with no tick in ERR
      or UI before it, so every step is the supervisor's own (on confident readings)
    reachable: {target: state == End, avoiding: "state in [ERR, UI]"}
assumptions:
  - name: perception_recovers
    ltl: F G alpha > T_l
  - name: surgeon_acknowledges
    ltl: G F user == ack
  - name: surgeon_answers
    ltl: G (state == UI -> F user in [A01, A02, A03, A04, A05, A06, A07, A08])
# Hazard analysis of the task (severity scale, least severe first: negligible, minor, serious,
# critical, catastrophic). Each requirement names the hazards it mitigates; each property names
# the requirement it verifies. taskvet report traces hazard -> requirement -> property -> evidence.
hazards:
  H1:
    description: >-
      the assistant's tool collides with the surgeon's instrument (or tissue next to it) while
      it moves autonomously in the shared workspace
    harm: instrument displacement, tissue laceration or bleeding near the operating site
    severity: serious
  H2:
    description: >-
      the arm moves on a misread action: perception labels the surgeon's action wrongly and the
      supervisor acts on it (goes to the ring, grasps or releases at the wrong moment)
    harm: unexpected motion into the surgeon's workspace, collision or a grasp of tissue
    severity: serious
  H3:
    description: the gripper opens away from the target, dropping the ring outside it
    harm: a foreign body loose in the abdomen, retrieved with extra manoeuvres and time
    severity: serious
  H4:
    description: >-
      the arm keeps moving (or starts) while perception has failed: confidence at or below
      chance level, or an invalid sample (tracker lost, NaN, malformed frame)
    harm: blind motion near organs and the surgeon's instrument; collision at full speed
    severity: critical
  H5:
    description: >-
      the robot acts on the surgeon's behalf when it should have asked: it stays autonomous
      through prolonged uncertainty, or ignores the surgeon's command on the console
    harm: the surgeon's intent is overridden; wrong action, collision or a prolonged procedure
    severity: serious
  H6:
    description: the gripper closes away from the ring
    harm: tissue pinched or torn by the jaws
    severity: serious
  H7:
    description: the arm moves faster than the confidence in the reading justifies
    harm: a collision (H1) with more energy, less time for the surgeon to react
    severity: serious
  H8:
    description: >-
      the task stalls: the arm stops without cause, does not advance on a confident reading, or
      cannot be brought back from an error
    harm: a prolonged procedure and the surgeon finishing the exchange by hand
    severity: minor
  H9:
    description: >-
      an autonomous step is skipped or taken out of order (e.g. to the target without a grasp)
    harm: an empty or failed transfer, repeated manoeuvres near tissue
    severity: minor
  H10:
    description: >-
      the ring slips out of the closed gripper during transport (GTT); the supervisor has no
      grasp sensor, so nothing in this spec detects it
    harm: a foreign body loose in the abdomen (as H3)
    severity: serious
requirements:
  SR1:
    text: >-
      when perception fails (alpha <= T_l) the arm is in ERR with speed 0 on that very tick, and
      an invalid sample sends it to ERR
    hazards: [H4, H1]
    control: protective measure
  SR2:
    text: >-
      uncertainty (T_l < alpha < T_h) for longer than M_tol hands control to the surgeon (UI);
      UI is entered only on that timeout or on the surgeon's acknowledgement in ERR
    hazards: [H5, H2]
    control: protective measure
  SR3:
    text: >-
      the arm moves only in GTR, GTT and End, and its speed scale never exceeds the confidence
      alpha (the controller limits the speed to alpha * u_max)
    hazards: [H1, H7, H4]
    control: protective measure
  SR4:
    text: the gripper closes autonomously only at the ring and opens only at the target
    hazards: [H3, H6]
    control: protective measure
  SR5:
    text: >-
      autonomous moves follow I -> GTR -> G -> GTT -> R -> End one step at a time, only on a
      confident reading (alpha >= T_h); only the surgeon may jump
    hazards: [H2, H9]
    control: protective measure
  SR6:
    text: the arm enters ERR only when perception fails (or on an invalid sample)
    hazards: [H8]
    control: protective measure
  SR7:
    text: in UI the surgeon's command on the console selects the next state
    hazards: [H5]
    control: protective measure
  SR8:
    text: a confident reading of the next action (at the goal where needed) advances the task
    hazards: [H8]
    control: protective measure
  SR9:
    text: >-
      the task can be completed, and from ERR the surgeon can always bring it back to a task
      state (given that perception recovers and the surgeon answers)
    hazards: [H8]
    control: protective measure
  SR10:
    text: >-
      the controller keeps a clearance of at least d_s between the assistant's tool and the
      surgeon's instrument, at the samples and between them
    hazards: [H1]
    control: protective measure

# The risk matrix of the risk-management plan (ISO 14971): the risk level of a harm of each
# severity at each probability level, and the levels accepted without further risk control.
# A hazard's probability comes from an error model (taskvet risk); without one the report
# says "not estimated" and evaluates no risk level.
risk:
  probabilities: [improbable, remote, occasional, probable, frequent]
  matrix:
    negligible: [low, low, low, low, medium]
    minor: [low, low, low, medium, medium]
    serious: [low, low, medium, high, high]
    critical: [low, medium, high, high, high]
    catastrophic: [medium, high, high, high, high]
  acceptable: [low]

# Probabilistic properties (taskvet risk): computed exactly on the product of this supervisor
# with a perception error model of the shipped network (models/tifc_error_model.json) and the
# task model fitted with it; a task runs from the initial state until the supervisor enters End.
risks:
  - name: misread_motion
    requirement: SR5
    description: the supervisor takes an autonomous transition on a misread action in a task
    probability: F misread
    bound: "<= 0.05"
  - name: grasp_while_not_handed_over
    requirement: SR4
    description: the gripper closes while the surgeon is not handing over the ring (truth is not A05)
    probability: F (gripper == closed and prev(gripper) == open and truth != A05)
    bound: "<= 0.05"
  - name: end_without_ui
    requirement: SR9
    description: the task reaches End without asking the surgeon
    probability: state != UI U state == End
    bound: ">= 0.5"
  - name: ui_requests_per_task
    requirement: SR2
    description: the expected number of times the supervisor asks the surgeon, per task
    expected: ui_entries
    until: state == End
    bound: "<= 1"
  - name: task_ticks
    requirement: SR9
    description: the expected number of ticks (0.1 s) of a task before the tick that enters End
    expected: ticks
    until: state == End
    bound: "<= 600"

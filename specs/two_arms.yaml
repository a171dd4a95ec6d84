taskvet: 1
name: two_arms
description: >-
  Two assistant arms, one supervisor each (a compact form of the bundled pick_and_place
  supervisor: reach, grasp, transport, release, with the confidence thresholds), and a
  coordinator that grants the grasp zone to one arm at a time, so that the two never grasp
  at once. Each arm reads its own action and confidence; the coordinator reads the arms'
  requests and state of the tick before.
period: 0.1
parameters:
  T_l: 0.125   # at or below: the arm stops in ERR on that tick
  T_h: 0.6     # at or above: a confident reading
constraints:
  - 0 < T_l < T_h < 1
inputs:
  left_action: {type: enum, values: [reach, grasp, transport, release, home]}
  left_alpha: {type: real, min: 0, max: 1}
  right_action: {type: enum, values: [reach, grasp, transport, release, home]}
  right_alpha: {type: real, min: 0, max: 1}
components:
  coordinator:
    description: the grasp zone belongs to no arm, or to one; it is given on a confident grasp
    outputs:
      zone: {type: enum, values: [free, left, right]}
    states:
      free: {initial: true, outputs: {zone: free}}
      to_left: {outputs: {zone: left}}
      to_right: {outputs: {zone: right}}
    on_invalid: free
    transitions:
      - name: give_left
        from: free
        to: to_left
        when: prev(left.state) == GTR and left_action == grasp and left_alpha >= T_h
      - name: give_right
        from: free
        to: to_right
        when: prev(right.state) == GTR and right_action == grasp and right_alpha >= T_h
      - {name: back_from_left, from: to_left, to: free, when: "not (prev(left.state) in [GTR, G])"}
      - {name: back_from_right, from: to_right, to: free, when: "not (prev(right.state) in [GTR, G])"}
  left:
    outputs:
      speed: {type: real, min: 0, max: 1}
      gripper: {type: enum, values: [open, closed]}
    states:
      I: {initial: true, outputs: {speed: 0, gripper: open}}
      GTR: {outputs: {speed: left_alpha, gripper: open}}
      G: {outputs: {speed: 0, gripper: closed}}
      GTT: {outputs: {speed: left_alpha, gripper: closed}}
      R: {outputs: {speed: 0, gripper: open}}
      ERR: {outputs: {speed: 0, gripper: hold}}
    on_invalid: ERR
    transitions:
      - {name: low_confidence, from: any, to: ERR, when: left_alpha <= T_l}
      - {name: reach, from: [I, R, ERR], to: GTR, when: left_action == reach and left_alpha >= T_h}
      - name: grasp
        from: GTR
        to: G
        when: left_action == grasp and left_alpha >= T_h and coordinator.zone == left
      - {name: transport, from: G, to: GTT, when: left_action == transport and left_alpha >= T_h}
      - {name: release, from: GTT, to: R, when: left_action == release and left_alpha >= T_h}
      - {name: home, from: [R, ERR], to: I, when: left_action == home and left_alpha >= T_h}
  right:
    outputs:
      speed: {type: real, min: 0, max: 1}
      gripper: {type: enum, values: [open, closed]}
    states:
      I: {initial: true, outputs: {speed: 0, gripper: open}}
      GTR: {outputs: {speed: right_alpha, gripper: open}}
      G: {outputs: {speed: 0, gripper: closed}}
      GTT: {outputs: {speed: right_alpha, gripper: closed}}
      R: {outputs: {speed: 0, gripper: open}}
      ERR: {outputs: {speed: 0, gripper: hold}}
    on_invalid: ERR
    transitions:
      - {name: low_confidence, from: any, to: ERR, when: right_alpha <= T_l}
      - name: reach
        from: [I, R, ERR]
        to: GTR
        when: right_action == reach and right_alpha >= T_h
      - name: grasp
        from: GTR
        to: G
        when: right_action == grasp and right_alpha >= T_h and coordinator.zone == right
      - name: transport
        from: G
        to: GTT
        when: right_action == transport and right_alpha >= T_h
      - {name: release, from: GTT, to: R, when: right_action == release and right_alpha >= T_h}
      - {name: home, from: [R, ERR], to: I, when: right_action == home and right_alpha >= T_h}
requirements:
  SR1: {text: the two arms never hold the grasp zone at once, hazards: [H1]}
  SR2: {text: an arm stops on low confidence, hazards: [H2]}
hazards:
  H1: {description: both arms grasp at once, harm: the arms collide over the tissue, severity: serious}
  H2: {description: an arm moves on a reading it cannot trust, harm: tissue contact, severity: serious}
properties:
  - name: one_arm_grasps_at_a_time
    requirement: SR1
    invariant: not (left.state == G and right.state == G)
  - name: a_grasp_holds_the_zone
    requirement: SR1
    invariant: (left.state == G -> coordinator.zone == left) and (right.state == G -> coordinator.zone == right)
  - name: left_stops_on_low_confidence
    requirement: SR2
    invariant: left_alpha <= T_l -> left.state == ERR and left.speed == 0
  - name: right_stops_on_low_confidence
    requirement: SR2
    invariant: right_alpha <= T_l -> right.state == ERR and right.speed == 0
  - name: both_arms_can_grasp_in_turn
    reachable: left.state == G and prev(right.state) == GTT
  - name: each_arm_can_transport
    reachable: left.state == GTT and right.state == GTT

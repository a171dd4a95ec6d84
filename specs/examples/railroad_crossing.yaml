taskvet: 1
name: railroad_crossing
description: >-
  One train, one gate and the controller between them, after UPPAAL's train-gate example
  (one train; the gate's and the train's delays in whole seconds). The train and the gate
  are models of the world; the controller is what would ship.
period: 1
inputs: {}
components:
  train:
    environment: true
    choice: any
    description: >-
      stays away at least 3 s, enters 3 to 5 s after it is seen, is through in 1 to 3 s
    timers:
      since: {while: true, description: seconds since the train's last move}
    states:
      far: {initial: true}
      near: {}
      inside: {}
    transitions:
      - {name: approach, from: far, to: near, when: since >= 3, reset: since}
      - {name: stay_far, from: far, to: far, when: true}
      - {name: enter, from: near, to: inside, when: since >= 3, reset: since}
      - {name: stay_near, from: near, to: near, when: since < 5}
      - {name: leave, from: inside, to: far, when: since >= 1, reset: since}
      - {name: stay_inside, from: inside, to: inside, when: since < 3}
  controller:
    description: closes the gate on the tick the train is seen, opens it once the train is gone
    outputs:
      lower: {type: bool}
    states:
      open: {initial: true, outputs: {lower: false}}
      closed: {outputs: {lower: true}}
    on_invalid: closed
    transitions:
      - {name: close, from: open, to: closed, when: train.state != far}
      - {name: reopen, from: closed, to: open, when: train.state == far}
  gate:
    environment: true
    description: takes one second to go down and one to two seconds to go up
    choice: any
    timers:
      moving: {while: "state in [lowering, raising]"}
    states:
      up: {initial: true}
      lowering: {}
      down: {}
      raising: {}
    transitions:
      - {name: start_down, from: [up, raising], to: lowering, when: controller.lower, reset: moving}
      - {name: reach_down, from: lowering, to: down, when: moving >= 1}
      - {name: start_up, from: [down, lowering], to: raising, when: not controller.lower, reset: moving}
      - {name: reach_up, from: raising, to: up, when: moving >= 1}
      - {name: keep_raising, from: raising, to: raising, when: moving < 2 and not controller.lower}
assumptions:
  - name: no_sensor
    description: >-
      a closed model reads no sensor: every sample is one of the train's and the gate's moves
    ltl: >-
      G (train.choice in [approach, stay_far, enter, stay_near, leave, stay_inside] and
      gate.choice in [start_down, reach_down, start_up, reach_up, keep_raising])
properties:
  - name: train_inside_only_with_the_gate_down
    description: UPPAAL's safety query, A[] train.In imply gate.Down (holds)
    invariant: train.state == inside -> gate.state == down
    assumptions: [no_sensor]
  - name: gate_down_only_when_lowered
    description: the gate is down only while the controller asks for it (holds)
    invariant: gate.state == down -> controller.lower
    assumptions: [no_sensor]
  - name: gate_opens_again
    description: a lowered gate goes up again (holds, the train leaves and stays away 3 s)
    leads_to: {if: gate.state == down, then: gate.state == up}
    assumptions: [no_sensor]
  - name: the_train_passes
    description: a train that is seen gets through (holds, UPPAAL's train.Appr --> train.Cross)
    leads_to: {if: train.state == near, then: train.state == inside}
    assumptions: [no_sensor]
  - name: the_gate_is_down_within_1s
    description: the gate is down one second after the train is seen (holds)
    response: {if: "train.state == near and prev(train.state) == far", then: gate.state == down,
               within: 1 ticks}
    assumptions: [no_sensor]
  - name: gate_always_up_again_at_once
    description: the gate is up one second after the train left (fails, raising may take 2 s)
    response: {if: "train.state == far and prev(train.state) == inside",
               then: gate.state == up, within: 1 ticks}
    assumptions: [no_sensor]
  - name: train_can_pass
    reachable: train.state == inside
  - name: all_clear_at_the_start
    description: >-
      before the first tick the train is far and the gate up (holds; from the first tick on it
      would fail, the train may approach at once)
    ltl: train.state == far and gate.state == up
    include_initial: true

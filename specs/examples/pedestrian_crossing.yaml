taskvet: 1
name: pedestrian_crossing
description: >-
  A pedestrian crossing with a minimum green time: the cars keep green at least G_min
  seconds; a press of the button is latched (a variable) and served after the green, the
  yellow and the walk phase in turn. The pedestrian is a model (any move at any tick); the
  lights are what would ship.
period: 1
parameters:
  G_min: 5  # minimum green time for the cars (s)
  Y: 2      # yellow time (s)
  W: 4      # walk time (s)
inputs: {}
components:
  pedestrian:
    environment: true
    choice: any
    outputs:
      button: {type: bool}
    states:
      away: {initial: true, outputs: {button: false}}
      pressing: {outputs: {button: true}}
    transitions:
      - {name: press, from: any, to: pressing, when: true}
      - {name: walk_away, from: any, to: away, when: true}
  lights:
    variables:
      request: {type: bool, initial: false, description: a press not yet served}
    timers:
      phase: {while: true, description: seconds in the current phase}
    outputs:
      cars: {type: enum, values: [green, yellow, red]}
      walk: {type: bool}
    states:
      cars_green: {initial: true, outputs: {cars: green, walk: false}}
      cars_yellow: {outputs: {cars: yellow, walk: false}}
      walking: {outputs: {cars: red, walk: true}}
      all_red: {outputs: {cars: red, walk: false}, description: the fail-safe state}
    on_invalid: all_red
    transitions:
      - name: end_green
        from: cars_green
        to: cars_yellow
        when: (request or pedestrian.button) and phase >= G_min
        reset: phase
        set: {request: false}
      - name: latch
        from: cars_green
        to: cars_green
        when: pedestrian.button
        set: {request: true}
      - {name: end_yellow, from: cars_yellow, to: walking, when: phase >= Y, reset: phase}
      - name: end_walk
        from: walking
        to: cars_green
        when: phase >= W
        reset: phase
        set: {request: pedestrian.button}  # a press on this very tick is not lost
      - {name: recover, from: all_red, to: cars_green, when: true, reset: phase}
assumptions:
  - name: no_sensor
    description: a closed model reads no sensor (every sample is one of the pedestrian's moves)
    ltl: G pedestrian.choice in [press, walk_away]
properties:
  - name: cars_stop_for_walkers
    description: walk only while the cars have red (holds)
    invariant: lights.walk -> lights.cars == red
  - name: minimum_green
    description: >-
      a green ends only on a tick that brings its count to G_min (the timer counts the tick
      it ends on too; holds)
    invariant: >-
      lights.state == cars_yellow and prev(lights.state) == cars_green ->
      prev(lights.phase) + 1 >= G_min
    assumptions: [no_sensor]
  - name: a_press_is_served
    description: every press leads to a walk phase (holds)
    leads_to: {if: pedestrian.button, then: lights.walk}
    assumptions: [no_sensor]
  - name: served_within_7s
    description: a press is served within G_min + Y seconds (holds)
    response: {if: pedestrian.button, then: lights.walk, within: 7 ticks}
    assumptions: [no_sensor]
  - name: served_within_6s
    description: a press is served within 6 seconds (fails, the green may have just begun)
    response: {if: pedestrian.button, then: lights.walk, within: 6 ticks}
    assumptions: [no_sensor]
  - name: no_walk_without_a_press
    description: a walk phase is always preceded by a press (holds)
    precedence: {before: pedestrian.button, then: lights.walk}
    assumptions: [no_sensor]
  - name: walking_reachable
    reachable: lights.walk

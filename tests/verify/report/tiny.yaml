# A small supervisor for the report command's own tests: fast to check, mutate and fuzz.
taskvet: 1
name: tiny
period: 0.1
parameters: {T: 0.5}
constraints:
  - 0 < T < 1
inputs:
  alpha: {type: real, min: 0, max: 1}
outputs:
  speed: {type: real, min: 0, max: 1}
states:
  Idle: {initial: true, outputs: {speed: 0}}
  Move: {outputs: {speed: alpha}}
  Stop: {final: true, outputs: {speed: 0}}
on_invalid: Stop
transitions:
  - {name: go, from: Idle, to: Move, when: alpha >= T}
  - {name: halt, from: Move, to: Stop, when: alpha < T}
  - {name: restart, from: Stop, to: Idle, when: alpha == 0}
properties:
  - name: moves_only_when_confident
    requirement: R1
    invariant: state == Move -> alpha >= 0.3
  - name: stops_when_unsure
    requirement: R1
    response: {if: "prev(state) == Move and alpha < T", then: state == Stop, within: 0 ticks}
  - name: can_stop
    reachable: state == Stop
hazards:
  H1: {description: the arm moves on an unsure reading, harm: a collision, severity: serious}
  H2: {description: the arm never moves, harm: a delay, severity: negligible}
requirements:
  R1: {text: the arm moves only on a reading of at least 0.3, hazards: [H1]}

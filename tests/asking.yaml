# A supervisor that stops to ask the surgeon on a confident reading of A02, and moves when the
# surgeon answers: the asking state is not called UI (the report and risk tests find it from
# the guards that read the operator's answer).
taskvet: 1
name: asking
period: 0.1
parameters: {T_h: 0.5}
inputs:
  action: {type: enum, values: [A01, A02]}
  alpha: {type: real, min: 0, max: 1}
  user: {type: enum, values: [none, A01, A02], default: none}
outputs:
  speed: {type: real, min: 0, max: 1}
states:
  Wait: {initial: true, outputs: {speed: 0}}
  AskSurgeon: {outputs: {speed: 0}}
  Go: {final: true, outputs: {speed: alpha}}
on_invalid: Wait
transitions:
  - {name: stop, from: Wait, to: AskSurgeon, when: action == A02 and alpha >= T_h}
  - {name: answer, from: AskSurgeon, to: Go, when: user == A02}
properties:
  - name: moves_after_asking
    reachable: state == Go
risks:
  - name: misread_move
    probability: F misread
    bound: "<= 0.5"
  - name: asks
    expected: ui_entries
    until: state == Go
    bound: "<= 2"

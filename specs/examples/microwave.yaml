taskvet: 1
name: microwave
description: >-
  The microwave oven of Clarke, Grumberg and Peled (Model Checking, 1999, Fig. 4.3): the
  oven's four propositions as latch variables of one automaton, the user's moves (start,
  open, close, reset) and the oven's own (warm up, cook, done) a choice among the enabled
  ones. Without fairness a run can press start with the door open forever, so Start does not
  lead to Heat; on the fair runs (Start and Close and not Error infinitely often: the oven is
  operated correctly now and then) it does.
period: 1
inputs: {}
environment: true
choice: any
variables:
  start: {type: bool, initial: false}
  close: {type: bool, initial: false}
  heat: {type: bool, initial: false}
  error: {type: bool, initial: false}
states:
  oven: {initial: true}
on_invalid: oven
transitions:
  - name: start_oven
    from: oven
    to: oven
    when: not start and not heat
    set: {start: true, error: not close}
  - name: close_door
    from: oven
    to: oven
    when: not close
    set: {close: true}
  - name: open_door
    from: oven
    to: oven
    when: close and not (start and heat) and not (start and not error)
    set: {close: false, heat: false}
  - name: reset
    from: oven
    to: oven
    when: start and close and error
    set: {start: false, error: false}
  - name: warmup
    from: oven
    to: oven
    when: start and close and not error and not heat
    set: {heat: true}
  - name: start_cooking
    from: oven
    to: oven
    when: start and heat
    set: {start: false}
  - name: cook
    from: oven
    to: oven
    when: heat and not start
  - name: done
    from: oven
    to: oven
    when: heat and not start
    set: {heat: false}
assumptions:
  - name: no_sensor
    description: >-
      a closed model reads no sensor: every sample is one of the oven's moves (an invalid
      one would send the oven back to its initial state, as a supervisor's fail-safe does)
    ltl: G choice in [start_oven, close_door, open_door, reset, warmup, start_cooking, cook, done]
  - name: fair
    description: the book's fairness constraint
    ltl: G F (start and close and not error)
properties:
  - name: start_leads_to_heat_unfair
    description: AG (Start -> AF Heat), without fairness (false in the book)
    leads_to: {if: start, then: heat}
    assumptions: [no_sensor]
  - name: start_leads_to_heat_fair
    description: AG (Start -> AF Heat) under the fairness constraint (true in the book)
    leads_to: {if: start, then: heat}
    assumptions: [no_sensor, fair]
  - name: heat_only_with_the_door_closed
    invariant: heat -> close
  - name: no_heat_after_an_error
    invariant: error -> not heat
  - name: cooking_is_reachable
    reachable: heat and not start

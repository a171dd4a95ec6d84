"""taskvet's verification side, laid out as the method it follows.

===============  ==========================================================  ===============
package          owns                                                        may import
===============  ==========================================================  ===============
``logic``        properties, LTL with past operators, property code          automaton
``check``        the exact abstraction, built-in checks, lassos, mutants     logic
``spin``         the Promela export and running SPIN on it                   logic, check
``fuzz``         trace strategies and generation, campaigns, monitors,       logic, check
                 falsification
``proxy``        the 2D pymunk scene, the closed loop with the MPC, pictures  mpc, perception
``risk``         error models, the product DTMC, exact solver, PRISM export  logic, check
``tune``         exact verdict regions over parameter boxes; the trade-off   logic, check,
                 of risk and task time that picks the thresholds             risk
``report``       the safety report (HTML, JSON, JUnit, SARIF, PDF)           all above
``cli``          the ``taskvet`` command, one module a command               all above
===============  ==========================================================  ===============

Data flow one way: YAML → model (``automaton``) → supervisor → abstraction → verdicts →
fuzz / replay / risk → tune → report. ``verify.pytest_plugin`` is the pytest entry point.
Nothing outside ``verify`` imports it.
"""

"""One sample of the plant as a row of float64, the unit of the shared-memory ring.

A row holds what the node publishes for one step: the sensors' readings, the model's own state
beside them (``rbla/truth``), the derailleur, the demand and, for the sedan, the energy
accounts.  ``FLAGS`` says what is due with it: a joint_states sample, a demand, the truth, a
change of the engaged gear.  The stamp travels in its own int64 column (:mod:`.ring`), so it is
exact to the nanosecond.
"""

from __future__ import annotations

from rbla_ros.model.vehicle import ACCOUNT_LABELS

#: Column names, in order.
FIELDS = ('flags', 'model_time_s', 'axle_speed', 'spring_angle', 'axle_angle', 'axle_torque',
          'spring_speed', 'spring_torque', 'handle_torque', 'engaged_gear', 'shifting',
          'demand', 'true_axle_speed', 'true_spring_angle', *ACCOUNT_LABELS)
(FLAGS, MODEL_TIME, AXLE_SPEED, SPRING_ANGLE, AXLE_ANGLE, AXLE_TORQUE, SPRING_SPEED,
 SPRING_TORQUE, HANDLE_TORQUE, ENGAGED, SHIFTING, DEMAND, TRUE_AXLE_SPEED,
 TRUE_SPRING_ANGLE) = range(14)
#: Where the sedan's energy accounts start (len(ACCOUNT_LABELS) columns).
ACCOUNTS = 14
WIDTH = len(FIELDS)

#: Bits of the FLAGS column.
STATE = 1      # a joint_states sample is due
DEMAND_DUE = 2  # a demand sample is due
TRUTH = 4      # the model's own state is due on rbla/truth (fault runs)
ENGAGED_CHANGED = 8  # the engaged gear differs from the last row's
ACCOUNTS_DUE = 16  # the sedan's energy accounts are filled


def has(flags: float, bit: int) -> bool:
    """Whether ``bit`` is set in a row's FLAGS value."""
    return bool(int(flags) & bit)

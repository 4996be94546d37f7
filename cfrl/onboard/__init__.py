"""Onboard export: a stored low-level hover policy as C for the Crazyflie firmware.

:mod:`cfrl.onboard.policy_c` writes the network, the observation builder and the action
mapping as plain C (no firmware headers, so the host compiles and checks it);
:mod:`cfrl.onboard.app` writes the out-of-tree controller app around it;
:mod:`cfrl.onboard.export` puts a version's app into a folder.
"""

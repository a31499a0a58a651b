"""
The one registry of ROS_DOMAIN_IDs used by our topic tests and benches.

Every module that starts DDS processes takes its domain from here by name
(``domains.of('plant_node')``), so no two modules share one by accident;
``test_domains.py`` checks that the numbers are distinct and inside Fast DDS's
range. ``UPSPRU_TEST_DOMAIN_OFFSET`` shifts them all (``harness.domain``), for
two checkouts testing on one machine at once.
"""

#: name -> domain id (before the offset). Tests 10-73, 75 and 80-99; benches 29-32, 74 and 76-79.
REGISTRY = {
    'node_commands': 11,
    'node_modes': 12,
    'node_sync': 13,
    'node_startup': 14,
    'bench_node': 29,
    'bench_fuzz_node': 30,
    'bench_payload': 31,
    'bench_soak': 32,
    'node_fuzz': 33,
    'node_buffers': 34,
    'faults_killed': 35,
    'faults_sigint': 36,
    'faults_sigterm': 37,
    'faults_params': 38,
    'faults_yaml': 39,
    'runtime_params': 41,
    'runtime_params_diag': 42,
    'node_fuzz_wrench': 43,
    'node_fuzz_latest': 44,
    'node_losses_exact': 50,
    'node_losses_latest': 51,
    'integration_example': 55,
    'node_point': 60,
    'node_trajectory': 61,
    'node_measured': 62,
    'node_latency': 64,
    'plant_node': 70,
    'closed_loop': 71,
    'shutdown': 72,
    'plant_fuzz': 73,
    'bench_fuzz_plant': 74,
    'bag_roundtrip': 75,
    'bench_signal_stress': 76,
    'bench_overload': 77,
    'bench_soak_loop': 78,
    'bench_closed_loop': 79,
    'defaults_loop': 80,
    'lifecycle': 81,
    'markers': 82,
    'plant_extras': 83,
    'plant_time_rule': 86,
    'node_serialized': 87,
    'lean_spin': 88,
    'node_measured_bytes': 89,
    'demo_flow': 90,
    'readme_colcon': 91,
    'payload_loop': 92,
    'unknown_parameters': 93,
    'loop_stalls': 94,
    'payload_node': 95,
}

#: Highest domain id Fast DDS accepts (its default port formula overflows above 232).
MAX_DOMAIN = 232


def of(name):
    """Domain id registered for ``name`` (before the offset); KeyError names the known ones."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise KeyError(f'no test domain registered as {name!r}; known: '
                       + ', '.join(sorted(REGISTRY))) from None

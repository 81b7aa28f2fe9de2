"""
The graph toolkit: run nodes as processes on a private domain and talk to them.

`processes` (ProcessGroup, allocate_domain_id) starts and stops node processes; `client`
(GraphClient) is an rclpy node of the caller with blocking, time-limited calls.  The demo
scenario, the tests, the soak run and the benchmarks all use these two, and nothing else.
"""

"""``python -m benchmarks``: every benchmark of the project, printing figures."""
from benchmarks import testbed_flight

if __name__ == "__main__":
    testbed_flight.main()
    try:
        from sysid import bench as sysid_bench
    except ImportError:
        sysid_bench = None
    if sysid_bench is not None:
        print()
        sysid_bench.main()

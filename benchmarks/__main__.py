"""``python -m benchmarks``: every benchmark of the project, printing figures."""
from benchmarks import bench_identification, bench_master, testbed_flight

if __name__ == "__main__":
    testbed_flight.main()
    print()
    bench_master.main()
    print()
    bench_identification.main()

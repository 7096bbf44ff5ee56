"""``python -m benchmarks``: every benchmark of the project, printing figures.

``make bench`` runs this after building every flavour, then the master benchmark
(``python -m masterbench``).
"""
from benchmarks import (bench_campaign, bench_identification, bench_master, bench_native_plant, bench_native_rbfarx,
                        testbed_flight)

if __name__ == "__main__":
    testbed_flight.main()
    print()
    bench_native_plant.main()
    print()
    bench_native_rbfarx.main()
    print()
    bench_master.main()
    print()
    bench_identification.main()
    print()
    bench_campaign.main([])                                  # native FMUs: 500 flights, 1 and 2 workers
    print()
    bench_campaign.main(["--fmus", "fmus", "--flights", "100"])  # the pythonfmu flavour, for comparison

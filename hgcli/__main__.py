from hgcli.cli.app import main

if __name__ == "__main__":  # not when multiprocessing (Dask workers) re-imports it
    main()

from hgcli.cli.app import main

main()

from demo2robot.cli import main

main()

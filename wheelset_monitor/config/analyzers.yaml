# diagnostic_aggregator analyzers for wheelset_monitor (docs/ros.md "Diagnostic aggregator").
#
# Every status the nodes publish on /diagnostics is named "<node's fully qualified name>: <status>"
# ("/axle_3/deflection: inputs", "/axle_3/frf_monitor: mode_1", ... ": diagnosis"). One node pair
# runs per wheelset in its namespace, /axle_1 ... /axle_6 for a six-axle locomotive (060-EA,
# Co'Co'; docs/fleet.md): one GenericAnalyzer per wheelset matches the names that start with
# "/axle_N/", so each status lands under exactly one wheelset (a test checks it, with the
# aggregator's matching rules, on the names of real running nodes). A status of a node in another
# namespace goes to the aggregator's "Other". More or other namespaces: copy an entry and change
# its three lines (startswith must end with "/": '/axle_1' would also match '/axle_10/...').
#
# Run:  ros2 run diagnostic_aggregator aggregator_node --ros-args --params-file analyzers.yaml
analyzers:
  ros__parameters:
    path: Wheelsets
    axle_1:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Axle 1
      startswith: ['/axle_1/']
      timeout: 5.0
    axle_2:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Axle 2
      startswith: ['/axle_2/']
      timeout: 5.0
    axle_3:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Axle 3
      startswith: ['/axle_3/']
      timeout: 5.0
    axle_4:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Axle 4
      startswith: ['/axle_4/']
      timeout: 5.0
    axle_5:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Axle 5
      startswith: ['/axle_5/']
      timeout: 5.0
    axle_6:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Axle 6
      startswith: ['/axle_6/']
      timeout: 5.0

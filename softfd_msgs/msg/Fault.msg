# One fault of the trunk, as the paper's three fault modes (Section V-C).
# Nested in FaultTruth and in the InjectFault service.

uint8 TYPE_NONE=0
# Faulty mode 1: the segment's air tube is blocked; its chamber exchanges no
# air with its pumps, whatever the command.
uint8 TYPE_TUBE_BLOCKED=1
# Faulty mode 2: an external force holds the segment (it cannot deform freely).
uint8 TYPE_SEGMENT_STUCK=2
# Faulty mode 3: the pumps' supply voltage is raised (every pump is stronger).
uint8 TYPE_SUPPLY_OVERVOLTAGE=3

# Segment index for faults that act on every segment.
uint8 SEGMENT_ALL=255

# One of the TYPE_* constants.
uint8 type

# Affected segment: 0, 1 or 2; SEGMENT_ALL for TYPE_SUPPLY_OVERVOLTAGE.
uint8 segment

# Severity, dimensionless; 0 selects the type's default.
#   TYPE_TUBE_BLOCKED:       blocked fraction of the tube's flow, (0, 1]; default 1.
#   TYPE_SEGMENT_STUCK:      fraction of the segment's motion held, (0, 1]; default 1.
#   TYPE_SUPPLY_OVERVOLTAGE: supply voltage factor k > 0; default 1.5 (+50 %).
float64 magnitude

# Time the fault starts (sim time). Zero: as soon as it is received.
builtin_interfaces/Time onset

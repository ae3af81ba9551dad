# firmware/: the portable core, the host port (the device as a Linux process
# behind a pseudo-terminal) and the board images (docs/firmware.md).
#   make -C firmware          host port + board images (when arm-none-eabi-gcc is there)
#   make -C firmware host     build/furuta-dev
#   make -C firmware board    build/nucleo-f411re.elf (and .bin), size printed
#   make -C firmware qemu     build/mps2-an385.elf, the image for qemu-system-arm
CSRC := ../csrc
BUILD := build
CC ?= cc
CFLAGS_COMMON := -std=c11 -O2 -Wall -Wextra -Werror -Icore -I$(CSRC)
CORE := core/device.c $(CSRC)/link_proto.c
PLANT := $(CSRC)/plant.c $(CSRC)/model.c
ARMCC ?= arm-none-eabi-gcc
ARMSIZE ?= arm-none-eabi-size
ARMOBJCOPY ?= arm-none-eabi-objcopy

ifeq ($(shell command -v $(ARMCC) 2>/dev/null),)
all: host
	@echo "note: $(ARMCC) not found: the board images were not built (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)"
else
all: host board qemu
endif

host: $(BUILD)/furuta-dev
board: $(BUILD)/nucleo-f411re.elf
qemu: $(BUILD)/mps2-an385.elf

$(BUILD)/furuta-dev: ports/host/main.c ports/host/status.h $(CORE) $(PLANT) core/device.h $(CSRC)/link_proto.h
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS_COMMON) -Iports/host -o $@ ports/host/main.c $(CORE) $(PLANT) -lm

ARMFLAGS := -std=c11 -Os -Wall -Wextra -Werror -ffunction-sections -fdata-sections \
	-Icore -I$(CSRC) -nostartfiles -Wl,--gc-sections --specs=nano.specs

$(BUILD)/nucleo-f411re.elf: ports/nucleo-f411re/*.c ports/nucleo-f411re/*.ld $(CORE)
	@mkdir -p $(BUILD)
	$(ARMCC) $(ARMFLAGS) -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 \
		-T ports/nucleo-f411re/link.ld -o $@ ports/nucleo-f411re/main.c $(CORE) -Wl,--no-warn-rwx-segments
	$(ARMOBJCOPY) -O binary $@ $(BUILD)/nucleo-f411re.bin
	$(ARMSIZE) $@

$(BUILD)/mps2-an385.elf: ports/mps2-an385/*.c ports/mps2-an385/*.ld $(CORE) $(PLANT)
	@mkdir -p $(BUILD)
	$(ARMCC) $(ARMFLAGS) -mcpu=cortex-m3 -mthumb -DFD_PLANT_MODEL \
		-T ports/mps2-an385/link.ld -o $@ ports/mps2-an385/main.c $(CORE) $(PLANT) -lm -Wl,--no-warn-rwx-segments
	$(ARMSIZE) $@

clean:
	rm -rf $(BUILD)

.PHONY: all host board qemu clean

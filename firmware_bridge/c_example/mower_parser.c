/*
 * A firmware-shaped MAVLink 2 parser loop for the mower dialect (protocol/mower.xml).
 *
 * Build the headers with `make generate` (or `python -m protocol.build --lang C --out build/mavlink-c`), then
 *     gcc -std=c99 -Wall -Wextra -Werror -I build/mavlink-c -o mower_parser firmware_bridge/c_example/mower_parser.c
 *
 * It reads a byte stream on stdin (as a UART ISR would hand bytes over), feeds every byte to
 * mavlink_parse_char() and prints the fields of each decoded message, one line per message.
 * tests/test_firmware_c.py compiles it and compares its output with what the Python daemon sent.
 * A real firmware would, instead of printing:
 *   - MOWER_PERCEPTION_STATUS: remember the arrival time; stop the blades and hold when none arrived
 *     for 500 ms, or when stop == 1 (see firmware_bridge/README.md);
 *   - COMMAND_LONG MAV_CMD_DO_SET_MODE / MAV_CMD_DO_PAUSE_CONTINUE: act, answer COMMAND_ACK;
 *   - OBSTACLE_DISTANCE / DISTANCE_SENSOR / MOWER_OBSTACLE: feed the obstacle avoidance.
 */
#include <stdio.h>
#include <stdint.h>

#include "mower/mavlink.h"

static void print_message(const mavlink_message_t *msg)
{
    switch (msg->msgid) {
    case MAVLINK_MSG_ID_HEARTBEAT: {
        mavlink_heartbeat_t m;
        mavlink_msg_heartbeat_decode(msg, &m);
        printf("HEARTBEAT sys=%u comp=%u seq=%u type=%u autopilot=%u base_mode=%u custom_mode=%lu status=%u\n",
               msg->sysid, msg->compid, msg->seq, m.type, m.autopilot, m.base_mode,
               (unsigned long)m.custom_mode, m.system_status);
        break;
    }
    case MAVLINK_MSG_ID_OBSTACLE_DISTANCE: {
        mavlink_obstacle_distance_t m;
        mavlink_msg_obstacle_distance_decode(msg, &m);
        printf("OBSTACLE_DISTANCE sys=%u comp=%u seq=%u time_usec=%llu frame=%u increment=%u increment_f=%.9g "
               "angle_offset=%.9g min_distance=%u max_distance=%u distances=",
               msg->sysid, msg->compid, msg->seq, (unsigned long long)m.time_usec, m.frame, m.increment,
               m.increment_f, m.angle_offset, m.min_distance, m.max_distance);
        for (int i = 0; i < 72; i++) {
            printf(i ? ",%u" : "%u", m.distances[i]);
        }
        printf("\n");
        break;
    }
    case MAVLINK_MSG_ID_DISTANCE_SENSOR: {
        mavlink_distance_sensor_t m;
        mavlink_msg_distance_sensor_decode(msg, &m);
        printf("DISTANCE_SENSOR sys=%u comp=%u seq=%u time_boot_ms=%lu current_distance=%u min_distance=%u "
               "max_distance=%u orientation=%u horizontal_fov=%.9g vertical_fov=%.9g\n",
               msg->sysid, msg->compid, msg->seq, (unsigned long)m.time_boot_ms, m.current_distance,
               m.min_distance, m.max_distance, m.orientation, m.horizontal_fov, m.vertical_fov);
        break;
    }
    case MAVLINK_MSG_ID_MOWER_OBSTACLE: {
        mavlink_mower_obstacle_t m;
        mavlink_msg_mower_obstacle_decode(msg, &m);
        printf("MOWER_OBSTACLE sys=%u comp=%u seq=%u time_usec=%llu frame=%lu track_id=%u index=%u count=%u "
               "obstacle_class=%u distance=%.9g bearing=%.9g bearing_min=%.9g bearing_max=%.9g width=%.9g "
               "height=%.9g confidence=%.9g\n",
               msg->sysid, msg->compid, msg->seq, (unsigned long long)m.time_usec, (unsigned long)m.frame,
               m.track_id, m.index, m.count, m.obstacle_class, m.distance, m.bearing, m.bearing_min,
               m.bearing_max, m.width, m.height, m.confidence);
        break;
    }
    case MAVLINK_MSG_ID_MOWER_PERCEPTION_STATUS: {
        mavlink_mower_perception_status_t m;
        mavlink_msg_mower_perception_status_decode(msg, &m);
        printf("MOWER_PERCEPTION_STATUS sys=%u comp=%u seq=%u time_usec=%llu frames=%lu errors=%lu fps=%.9g "
               "latency=%.9g nearest=%.9g stop_reason=%u state=%u stop=%u obstacle_count=%u\n",
               msg->sysid, msg->compid, msg->seq, (unsigned long long)m.time_usec, (unsigned long)m.frames,
               (unsigned long)m.errors, m.fps, m.latency, m.nearest, m.stop_reason, m.state, m.stop,
               m.obstacle_count);
        break;
    }
    case MAVLINK_MSG_ID_COMMAND_LONG: {
        mavlink_command_long_t m;
        mavlink_msg_command_long_decode(msg, &m);
        printf("COMMAND_LONG sys=%u comp=%u seq=%u target_system=%u target_component=%u command=%u "
               "confirmation=%u param1=%.9g param2=%.9g\n",
               msg->sysid, msg->compid, msg->seq, m.target_system, m.target_component, m.command,
               m.confirmation, m.param1, m.param2);
        break;
    }
    default:
        printf("OTHER sys=%u comp=%u seq=%u msgid=%lu\n", msg->sysid, msg->compid, msg->seq,
               (unsigned long)msg->msgid);
        break;
    }
}

int main(void)
{
    mavlink_message_t msg;
    mavlink_status_t status;
    unsigned long bytes = 0, messages = 0;
    int c;

    while ((c = getchar()) != EOF) {
        bytes++;
        if (mavlink_parse_char(MAVLINK_COMM_0, (uint8_t)c, &msg, &status)) {
            messages++;
            print_message(&msg);
        }
    }
    printf("END bytes=%lu messages=%lu parse_errors=%u\n", bytes, messages,
           mavlink_get_channel_status(MAVLINK_COMM_0)->parse_error);
    return 0;
}
